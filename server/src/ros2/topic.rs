//! One ROS 2 topic from the console's side: its DDS names (`rt/…`,
//! `pkg::msg::dds_::Type_`), its QoS, a typed publisher or subscription on
//! it, and what discovery says of the other end (`TopicHealth`).

use std::cell::Cell;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

use rustdds::no_key::{DataReader, DataWriter};
use rustdds::{
    CDRDeserializerAdapter, CDRSerializerAdapter, DataWriterStatus, QosPolicies, QosPolicyBuilder, RTPSEntity,
    StatusEvented, TopicKind, policy,
};
use serde::{Deserialize, Serialize};

use super::discovery::{Participant, Ros2Error};
use super::msgs::Message;

/// Longest ROS 2 topic name the console accepts (ROS 2 allows 255 characters
/// after the `rt/` prefix).
pub const MAX_TOPIC_CHARS: usize = 255;

/// A topic's delivery, as ROS 2 names its profiles.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Reliability {
    /// Retransmitted until acknowledged (ROS 2's default, `rclcpp::QoS(10)`).
    Reliable,
    /// Sent once (`rclcpp::SensorDataQoS`): matches reliable and best-effort
    /// publishers alike.
    BestEffort,
}

/// The QoS of one of the console's endpoints: volatile, keep last `depth`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub reliability: Reliability,
    pub depth: i32,
}

impl Qos {
    /// ROS 2's default profile (`rclcpp::QoS(10)`): what the controllers'
    /// command subscriptions use.
    pub const DEFAULT: Qos = Qos {
        reliability: Reliability::Reliable,
        depth: 10,
    };
    /// ROS 2's sensor-data profile (best effort, keep last 5).
    pub const SENSOR_DATA: Qos = Qos {
        reliability: Reliability::BestEffort,
        depth: 5,
    };

    fn policies(&self) -> QosPolicies {
        let b = QosPolicyBuilder::new()
            .durability(policy::Durability::Volatile)
            .history(policy::History::KeepLast { depth: self.depth });
        match self.reliability {
            // A writer blocks at most this long on a full history (never
            // in practice at the depths here).
            Reliability::Reliable => b.reliable(rustdds::Duration::from_millis(100)),
            Reliability::BestEffort => b.best_effort(),
        }
        .build()
    }

    fn describe(&self) -> String {
        match self.reliability {
            Reliability::Reliable => format!("reliable, keep last {}", self.depth),
            Reliability::BestEffort => format!("best effort, keep last {}", self.depth),
        }
    }
}

/// A name ROS 2 would not accept as a topic.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not a ROS 2 topic name (letters, digits, `_` and `/`, at most {MAX_TOPIC_CHARS} characters)")]
pub struct BadTopicName(pub String);

/// Checks a ROS 2 topic name (`/joint_states`, `ns/pose`) and returns the
/// DDS topic name, `rt/` and the name without its leading slash.
pub fn dds_topic_name(ros: &str) -> Result<String, BadTopicName> {
    let bare = ros.strip_prefix('/').unwrap_or(ros);
    let ok = !bare.is_empty()
        && bare.len() <= MAX_TOPIC_CHARS
        && !bare.starts_with(|c: char| c.is_ascii_digit())
        && !bare.ends_with('/')
        && !bare.contains("//")
        && bare.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/');
    if ok {
        Ok(format!("rt/{bare}"))
    } else {
        Err(BadTopicName(ros.to_string()))
    }
}

/// `sensor_msgs::msg::dds_::JointState_` → `sensor_msgs/msg/JointState`.
fn ros_type_name(dds: &str) -> String {
    dds.replace("::dds_::", "::").trim_end_matches('_').replace("::", "/")
}

/// What discovery says of a topic's other end, for `/api/status`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, utoipa::ToSchema)]
pub struct TopicHealth {
    /// The ROS 2 topic (`/joint_states`).
    pub topic: String,
    /// Its message type (`sensor_msgs/msg/JointState`).
    pub type_name: String,
    /// `publish` (the console writes it) or `subscribe`.
    pub direction: String,
    /// The console's QoS on it.
    pub qos: String,
    /// Endpoints at the other end that match: subscribers of what the
    /// console publishes, publishers of what it subscribes to.
    pub matched: usize,
    /// Endpoints on the topic that cannot match, and why (a QoS policy or
    /// another type): visible before anything moves.
    pub unmatched: Vec<String>,
    /// Messages taken (subscriptions) or written (publishers).
    pub messages: u64,
    /// Messages that did not decode as the type, or did not fit (a joint
    /// missing, say).
    pub malformed: u64,
    /// Messages per second over the last second (subscriptions).
    pub rate_hz: Option<f64>,
    /// Since the last message arrived (ms); `None` before the first.
    pub last_message_age_ms: Option<f64>,
}

struct Names {
    ros: String,
    dds: String,
    qos: Qos,
}

impl Names {
    fn new(topic: &str, qos: Qos) -> Result<Names, Ros2Error> {
        Ok(Names {
            ros: format!("/{}", topic.strip_prefix('/').unwrap_or(topic)),
            dds: dds_topic_name(topic).map_err(|e| Ros2Error::Config {
                field: "topic",
                message: e.to_string(),
            })?,
            qos,
        })
    }
    fn health<M: Message>(&self, direction: &str) -> TopicHealth {
        TopicHealth {
            topic: self.ros.clone(),
            type_name: ros_type_name(M::TYPE_NAME),
            direction: direction.into(),
            qos: self.qos.describe(),
            ..TopicHealth::default()
        }
    }
}

fn dds_topic<M: Message>(p: &Participant, names: &Names) -> Result<rustdds::Topic, Ros2Error> {
    p.dds
        .create_topic(
            names.dds.clone(),
            M::TYPE_NAME.into(),
            &names.qos.policies(),
            TopicKind::NoKey,
        )
        .map_err(|e| Ros2Error::Dds(format!("topic {}: {e:?}", names.ros)))
}

/// Unmatched endpoints listed in a topic's health at most: discovery data
/// comes from the network.
const MAX_UNMATCHED_SHOWN: usize = 8;

/// Counts one discovered endpoint on the topic as matched, or says why it
/// cannot match (another type, a QoS policy).
fn tally<M: Message>(
    h: &mut TopicHealth,
    peer: &str,
    type_name: &str,
    failure: Option<rustdds::qos::QosPolicyId>,
    qos: &Qos,
) {
    let why = if type_name != M::TYPE_NAME {
        format!("a {peer} of type {}", ros_type_name(type_name))
    } else if let Some(policy) = failure {
        format!(
            "a {peer} whose {} does not match the console's ({})",
            policy_name(policy),
            qos.describe()
        )
    } else {
        h.matched += 1;
        return;
    };
    match h.unmatched.len() {
        n if n < MAX_UNMATCHED_SHOWN => h.unmatched.push(why),
        n if n == MAX_UNMATCHED_SHOWN => h.unmatched.push("and more".into()),
        _ => {}
    }
}

fn policy_name(id: rustdds::qos::QosPolicyId) -> String {
    format!("{id:?}").to_lowercase()
}

/// A typed publisher on one topic.
pub struct Publisher<M: Message> {
    writer: DataWriter<M, CDRSerializerAdapter<M>>,
    participant: Participant,
    names: Names,
    written: u64,
    /// Matched subscribers: the writer reports changes as events.
    matched: Cell<i32>,
}

impl<M: Message> Publisher<M> {
    pub fn new(participant: &Participant, topic: &str, qos: Qos) -> Result<Publisher<M>, Ros2Error> {
        let names = Names::new(topic, qos)?;
        let t = dds_topic::<M>(participant, &names)?;
        let publisher = participant
            .dds
            .create_publisher(&qos.policies())
            .map_err(|e| Ros2Error::Dds(format!("publisher: {e:?}")))?;
        let writer = publisher
            .create_datawriter_no_key::<M, CDRSerializerAdapter<M>>(&t, None)
            .map_err(|e| Ros2Error::Dds(format!("writer on {}: {e:?}", names.ros)))?;
        Ok(Publisher {
            writer,
            participant: participant.clone(),
            names,
            written: 0,
            matched: Cell::new(0),
        })
    }

    pub fn topic(&self) -> &str {
        &self.names.ros
    }

    /// Hands `message` to DDS (it sends from its own thread).
    pub fn publish(&mut self, message: M) -> Result<(), Ros2Error> {
        self.writer
            .write(message, None)
            .map_err(|e| Ros2Error::Dds(format!("write on {}: {e}", self.names.ros)))?;
        self.written += 1;
        Ok(())
    }

    /// Subscribers the writer has matched, as its last matched event said.
    pub fn subscribers(&self) -> usize {
        while let Some(status) = self.writer.try_recv_status() {
            if let DataWriterStatus::PublicationMatched { current, .. } = status {
                self.matched.set(current.count());
            }
        }
        self.matched.get().max(0) as usize
    }

    /// What discovery says of the topic's subscribers. It also corrects the
    /// match events' count, which misses events DDS dropped when they came
    /// faster than they were read.
    pub fn health(&self) -> TopicHealth {
        let mut h = self.names.health::<M>("publish");
        h.messages = self.written;
        let own = self.participant.dds.guid().prefix;
        let offered = self.names.qos.policies();
        for r in self.participant.dds.discovered_readers() {
            let sub = &r.subscription_topic_data;
            if sub.topic_name() != &self.names.dds || r.reader_proxy.remote_reader_guid.prefix == own {
                continue;
            }
            let failure = offered.compliance_failure_wrt(&sub.qos());
            tally::<M>(&mut h, "subscriber", sub.type_name(), failure, &self.names.qos);
        }
        self.subscribers();
        if h.matched == 0 {
            self.matched.set(0);
        }
        h
    }
}

/// Arrivals over the last second, for the measured rate.
#[derive(Default)]
struct Arrivals {
    recent: VecDeque<Instant>,
    last: Option<Instant>,
}

impl Arrivals {
    fn note(&mut self, now: Instant) {
        self.recent.push_back(now);
        self.last = Some(now);
        while self
            .recent
            .front()
            .is_some_and(|t| now.duration_since(*t) > Duration::from_secs(1))
        {
            self.recent.pop_front();
        }
    }
    fn rate_hz(&self, now: Instant) -> f64 {
        self.recent
            .iter()
            .filter(|t| now.duration_since(**t) <= Duration::from_secs(1))
            .count() as f64
    }
}

/// A typed subscription on one topic. Messages are taken by whoever asks
/// (the control thread in a trial, the idle heartbeat between trials).
pub struct Subscription<M: Message> {
    reader: DataReader<M, CDRDeserializerAdapter<M>>,
    participant: Participant,
    names: Names,
    arrivals: Arrivals,
    taken: u64,
    malformed: u64,
    last_error: Option<String>,
}

impl<M: Message> Subscription<M> {
    pub fn new(participant: &Participant, topic: &str, qos: Qos) -> Result<Subscription<M>, Ros2Error> {
        let names = Names::new(topic, qos)?;
        let t = dds_topic::<M>(participant, &names)?;
        let subscriber = participant
            .dds
            .create_subscriber(&qos.policies())
            .map_err(|e| Ros2Error::Dds(format!("subscriber: {e:?}")))?;
        let reader = subscriber
            .create_datareader_no_key::<M, CDRDeserializerAdapter<M>>(&t, None)
            .map_err(|e| Ros2Error::Dds(format!("reader on {}: {e:?}", names.ros)))?;
        Ok(Subscription {
            reader,
            participant: participant.clone(),
            names,
            arrivals: Arrivals::default(),
            taken: 0,
            malformed: 0,
            last_error: None,
        })
    }

    pub fn topic(&self) -> &str {
        &self.names.ros
    }

    /// Every message that arrived since the last call, oldest first, with
    /// the instant it was taken. At most `limit`: a flood cannot hold the
    /// caller (the rest wait in DDS's history, which keeps the newest).
    pub fn take(&mut self, limit: usize) -> Vec<M> {
        let now = Instant::now();
        let mut out = Vec::new();
        // Refused samples count against the limit too.
        for _ in 0..limit {
            match self.reader.take_next_sample() {
                Ok(Some(sample)) => {
                    self.taken += 1;
                    self.arrivals.note(now);
                    out.push(sample.into_value());
                }
                Ok(None) => break,
                Err(e) => {
                    self.malformed += 1;
                    self.last_error = Some(format!("{e:?}"));
                }
            }
        }
        out
    }

    /// Counts a message that decoded but did not fit (`why` says how).
    pub fn refuse(&mut self, why: String) {
        self.malformed += 1;
        self.last_error = Some(why);
    }

    pub fn last_error(&self) -> Option<&str> {
        self.last_error.as_deref()
    }

    /// When the last message was taken.
    pub fn last_arrival(&self) -> Option<Instant> {
        self.arrivals.last
    }

    pub fn health(&self) -> TopicHealth {
        let now = Instant::now();
        let mut h = self.names.health::<M>("subscribe");
        h.messages = self.taken;
        h.malformed = self.malformed;
        h.rate_hz = Some(self.arrivals.rate_hz(now));
        h.last_message_age_ms = self.arrivals.last.map(|t| now.duration_since(t).as_secs_f64() * 1e3);
        let own = self.participant.dds.guid().prefix;
        let requested = self.names.qos.policies();
        for w in self.participant.dds.discovered_writers() {
            let publication = &w.publication_topic_data;
            if publication.topic_name != self.names.dds || w.writer_proxy.remote_writer_guid.prefix == own {
                continue;
            }
            let failure = publication.qos().compliance_failure_wrt(&requested);
            tally::<M>(&mut h, "publisher", &publication.type_name, failure, &self.names.qos);
        }
        h
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ros_names_map_to_dds_names() {
        assert_eq!(dds_topic_name("/joint_states").unwrap(), "rt/joint_states");
        assert_eq!(
            dds_topic_name("/forward_position_controller/commands").unwrap(),
            "rt/forward_position_controller/commands"
        );
        assert_eq!(dds_topic_name("ns/pose").unwrap(), "rt/ns/pose");
        for bad in ["", "/", "/a b", "/a//b", "/a/", "/1abc", "/é"] {
            assert!(dds_topic_name(bad).is_err(), "{bad}");
        }
        assert_eq!(
            ros_type_name("sensor_msgs::msg::dds_::JointState_"),
            "sensor_msgs/msg/JointState"
        );
    }
}
