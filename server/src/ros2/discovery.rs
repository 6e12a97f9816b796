//! `[server.ros2]`: which DDS domain the console joins and how far it looks
//! for other participants, following ROS 2's `ROS_DOMAIN_ID`,
//! `ROS_AUTOMATIC_DISCOVERY_RANGE` and `ROS_STATIC_PEERS`; and the one DDS
//! participant the console's ROS 2 link and mocap share.

use std::net::IpAddr;
use std::sync::Arc;

use rustdds::{DomainParticipant, DomainParticipantBuilder};
use serde::Deserialize;

/// `discovery`: how far the console looks for other DDS participants.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Discovery {
    /// This machine only (`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`): the
    /// participant uses the loopback interface alone, so no packet of it
    /// leaves the host.
    #[default]
    Localhost,
    /// Every interface's subnet, by multicast (`SUBNET`, ROS 2's default).
    Subnet,
}

/// The domains a participant may join: ROS 2 allows 0–232 on Linux (the
/// RTPS port formula runs out of ports above it).
pub const MAX_DOMAIN_ID: u16 = 232;

/// `[server.ros2]`, shared by a ROS 2 robot link and ROS 2 motion capture.
#[derive(Debug, Clone, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Config {
    /// The DDS domain; by default `ROS_DOMAIN_ID`, else 0.
    pub domain_id: Option<u16>,
    /// `"localhost"` (default) or `"subnet"`.
    pub discovery: Discovery,
    /// Static peers (`ROS_STATIC_PEERS`). Only loopback addresses can be
    /// honoured: the DDS library finds same-host participants by unicast
    /// itself, but has no list of remote unicast peers; a remote robot is
    /// found with `discovery = "subnet"`.
    pub peers: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Ros2Error {
    #[error("[server.ros2] {field}: {message}")]
    Config { field: &'static str, message: String },
    #[error("DDS: {0}")]
    Dds(String),
}

impl Ros2Config {
    /// The domain this config joins: its own, `ROS_DOMAIN_ID`, or 0.
    pub fn domain(&self) -> Result<u16, Ros2Error> {
        let id = match self.domain_id {
            Some(id) => id,
            None => match std::env::var("ROS_DOMAIN_ID") {
                Ok(v) if !v.trim().is_empty() => v.trim().parse().map_err(|_| Ros2Error::Config {
                    field: "domain_id",
                    message: format!("ROS_DOMAIN_ID `{v}` is not a number"),
                })?,
                _ => 0,
            },
        };
        if id > MAX_DOMAIN_ID {
            return Err(Ros2Error::Config {
                field: "domain_id",
                message: format!("{id} is above {MAX_DOMAIN_ID}, the largest ROS 2 domain"),
            });
        }
        Ok(id)
    }

    /// Checks what can be checked without the network.
    pub fn validate(&self) -> Result<(), Ros2Error> {
        self.domain()?;
        for p in &self.peers {
            let ip: IpAddr = p.trim().parse().map_err(|_| Ros2Error::Config {
                field: "peers",
                message: format!("`{p}` is not an IP address"),
            })?;
            if !ip.is_loopback() {
                return Err(Ros2Error::Config {
                    field: "peers",
                    message: format!(
                        "`{p}`: only this host's participants are found by unicast; reach a remote robot with discovery = \"subnet\""
                    ),
                });
            }
        }
        Ok(())
    }
}

/// The console's DDS participant, shared by its ROS 2 endpoints.
#[derive(Clone)]
pub struct Participant {
    pub(super) dds: Arc<DomainParticipant>,
    pub domain_id: u16,
    pub discovery: Discovery,
}

impl Participant {
    pub fn join(config: &Ros2Config) -> Result<Participant, Ros2Error> {
        config.validate()?;
        let domain_id = config.domain()?;
        let mut builder = DomainParticipantBuilder::new(domain_id);
        if config.discovery == Discovery::Localhost {
            builder = builder.with_only_networks([IpAddr::from([127, 0, 0, 1])]);
        }
        let dds = builder
            .build()
            .map_err(|e| Ros2Error::Dds(format!("cannot join domain {domain_id}: {e:?}")))?;
        Ok(Participant {
            dds: Arc::new(dds),
            domain_id,
            discovery: config.discovery,
        })
    }

    pub fn describe(&self) -> String {
        let range = match self.discovery {
            Discovery::Localhost => "localhost",
            Discovery::Subnet => "subnet",
        };
        format!("domain {} ({range})", self.domain_id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn remote_peers_and_large_domains_are_refused_by_name() {
        let c = Ros2Config {
            domain_id: Some(233),
            ..Ros2Config::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("domain_id"));
        let c = Ros2Config {
            peers: vec!["10.0.0.5".into()],
            ..Ros2Config::default()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("peers") && e.contains("subnet"), "{e}");
        let c = Ros2Config {
            domain_id: Some(7),
            peers: vec!["127.0.0.1".into()],
            ..Ros2Config::default()
        };
        assert_eq!(c.domain(), Ok(7));
        assert!(c.validate().is_ok());
    }
}
