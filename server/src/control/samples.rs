//! The live samples of a trial, from the control thread to whoever fans
//! them out: a single-producer single-consumer ring, allocated once per
//! trial. The control thread's push is wait-free, allocates nothing and
//! makes no system call; it wakes no one (the consumer polls). A full ring
//! drops the sample, counted: the control thread never waits.

use std::cell::UnsafeCell;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};

use ilc_core::kinematics::Pose;

use super::executor::LiveSample;

/// Mocap frames carried per sample (the rest still reach the trial's
/// alignment, and are counted as missing from the live recording): four
/// at 120 Hz is a 480 Hz camera system.
pub const MAX_FRAMES_PER_SAMPLE: usize = 4;

/// One mocap frame as the ring carries it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QueuedFrame {
    /// Capture time on the console's clock (s).
    pub capture_time_s: f64,
    /// `None`: the tool was not tracked (or the frame was a rejected jump).
    pub pose: Option<Pose>,
}

/// A sample as the consumer reads it.
pub struct QueuedSample<'a> {
    pub index: usize,
    pub time_s: f64,
    pub unix_ns: u64,
    pub commanded: &'a [f64],
    pub measured: &'a [f64],
    pub latest_pose: Option<Pose>,
    /// The mocap frames that arrived this period, oldest first.
    pub frames: &'a [QueuedFrame],
    /// Frames of this period beyond [`MAX_FRAMES_PER_SAMPLE`].
    pub frames_cut: usize,
}

#[derive(Clone, Copy)]
struct Meta {
    index: usize,
    time_s: f64,
    unix_ns: u64,
    latest_pose: Option<Pose>,
    frames: [QueuedFrame; MAX_FRAMES_PER_SAMPLE],
    frame_count: usize,
    frames_cut: usize,
}

struct Ring {
    dof: usize,
    /// A power of two.
    capacity: usize,
    /// The next slot the producer writes (only it stores).
    head: AtomicUsize,
    /// The next slot the consumer reads (only it stores).
    tail: AtomicUsize,
    meta: Box<[UnsafeCell<Meta>]>,
    /// `capacity × 2 × dof`: commanded, then measured, per slot.
    joints: Box<[UnsafeCell<f64>]>,
    closed: AtomicBool,
    dropped: AtomicU64,
}

// One thread writes a slot before publishing it (`head`, Release) and the
// other reads it only after seeing that (Acquire), and the reverse for
// reuse (`tail`): no slot is ever accessed by both at once.
unsafe impl Sync for Ring {}

/// The control thread's end.
pub struct SampleProducer(Arc<Ring>);
/// The fan-out's end.
pub struct SampleConsumer(Arc<Ring>);

/// A ring of at least `capacity` samples of `dof` joints each.
pub fn sample_queue(dof: usize, capacity: usize) -> (SampleProducer, SampleConsumer) {
    let capacity = capacity.max(2).next_power_of_two();
    let no_frame = QueuedFrame {
        capture_time_s: 0.0,
        pose: None,
    };
    let empty = Meta {
        index: 0,
        time_s: 0.0,
        unix_ns: 0,
        latest_pose: None,
        frames: [no_frame; MAX_FRAMES_PER_SAMPLE],
        frame_count: 0,
        frames_cut: 0,
    };
    let ring = Arc::new(Ring {
        dof,
        capacity,
        head: AtomicUsize::new(0),
        tail: AtomicUsize::new(0),
        meta: (0..capacity).map(|_| UnsafeCell::new(empty)).collect(),
        joints: (0..capacity * 2 * dof).map(|_| UnsafeCell::new(0.0)).collect(),
        closed: AtomicBool::new(false),
        dropped: AtomicU64::new(0),
    });
    (SampleProducer(ring.clone()), SampleConsumer(ring))
}

impl SampleProducer {
    /// Queues `s`; false (and counted) when the ring is full or the sample
    /// has another joint count. Wait-free: two atomic loads, copies, a store.
    pub fn push(&mut self, s: &LiveSample<'_>) -> bool {
        let r = &*self.0;
        let head = r.head.load(Ordering::Relaxed);
        if head.wrapping_sub(r.tail.load(Ordering::Acquire)) >= r.capacity
            || s.commanded.len() != r.dof
            || s.measured.len() != r.dof
        {
            r.dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        let slot = head & (r.capacity - 1);
        // SAFETY: the slot is between tail and head + capacity: the consumer
        // does not read it until `head` below publishes it.
        unsafe {
            let meta = &mut *r.meta[slot].get();
            meta.index = s.index;
            meta.time_s = s.time_s;
            meta.unix_ns = s.unix_ns;
            meta.latest_pose = s.latest_pose;
            meta.frame_count = s.frames.len().min(MAX_FRAMES_PER_SAMPLE);
            meta.frames_cut = s.frames.len() - meta.frame_count;
            for (slot, f) in meta.frames.iter_mut().zip(s.frames) {
                *slot = QueuedFrame {
                    capture_time_s: f.capture_time_s,
                    pose: f.pose,
                };
            }
            let base = slot * 2 * r.dof;
            for (k, v) in s.commanded.iter().chain(s.measured).enumerate() {
                *r.joints[base + k].get() = *v;
            }
        }
        r.head.store(head.wrapping_add(1), Ordering::Release);
        true
    }
}

impl Drop for SampleProducer {
    /// The trial is over: the consumer drains what is left and ends.
    fn drop(&mut self) {
        self.0.closed.store(true, Ordering::Release);
    }
}

impl SampleConsumer {
    /// Hands the oldest queued sample to `f`; false when there is none.
    pub fn pop(&mut self, f: impl FnOnce(QueuedSample<'_>)) -> bool {
        let r = &*self.0;
        let tail = r.tail.load(Ordering::Relaxed);
        if tail == r.head.load(Ordering::Acquire) {
            return false;
        }
        let slot = tail & (r.capacity - 1);
        // SAFETY: published by the producer's Release store of `head`, and
        // not reused until the Release store of `tail` below.
        let (meta, joints) = unsafe {
            let meta = *r.meta[slot].get();
            let base = slot * 2 * r.dof;
            let cells = &r.joints[base..base + 2 * r.dof];
            (
                meta,
                std::slice::from_raw_parts(cells.as_ptr() as *const f64, cells.len()),
            )
        };
        f(QueuedSample {
            index: meta.index,
            time_s: meta.time_s,
            unix_ns: meta.unix_ns,
            commanded: &joints[..r.dof],
            measured: &joints[r.dof..],
            latest_pose: meta.latest_pose,
            frames: &meta.frames[..meta.frame_count],
            frames_cut: meta.frames_cut,
        });
        r.tail.store(tail.wrapping_add(1), Ordering::Release);
        true
    }

    /// The producer is gone and every sample was read.
    pub fn finished(&self) -> bool {
        let r = &*self.0;
        r.closed.load(Ordering::Acquire) && r.tail.load(Ordering::Relaxed) == r.head.load(Ordering::Acquire)
    }

    /// Samples the full ring refused.
    pub fn dropped(&self) -> u64 {
        self.0.dropped.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(i: usize, q: &[f64]) -> LiveSample<'_> {
        LiveSample {
            index: i,
            time_s: i as f64 / 120.0,
            unix_ns: i as u64,
            commanded: q,
            measured: q,
            latest_pose: None,
            frames: &[],
        }
    }

    #[test]
    fn samples_arrive_in_order_and_whole_across_threads() {
        let (mut tx, mut rx) = sample_queue(3, 64);
        let producer = std::thread::spawn(move || {
            let mut sent = 0;
            for i in 0..100_000usize {
                let q = [i as f64, -(i as f64), 0.5];
                if tx.push(&sample(i, &q)) {
                    sent += 1;
                }
            }
            sent
        });
        let mut last = None;
        let mut got = 0;
        while !rx.finished() {
            rx.pop(|s| {
                assert_eq!(s.commanded, [s.index as f64, -(s.index as f64), 0.5]);
                assert_eq!(s.measured, s.commanded);
                assert!(last.is_none_or(|l| s.index > l), "out of order");
                last = Some(s.index);
                got += 1;
            });
        }
        let sent = producer.join().unwrap();
        assert_eq!(got, sent);
        assert_eq!(rx.dropped(), 100_000 - sent);
    }

    #[test]
    fn a_full_ring_drops_and_counts_and_never_waits() {
        let (mut tx, mut rx) = sample_queue(2, 4);
        let q = [1.0, 2.0];
        assert!((0..4).all(|i| tx.push(&sample(i, &q))));
        assert!(!tx.push(&sample(4, &q)));
        assert_eq!(rx.dropped(), 1);
        assert!(rx.pop(|s| assert_eq!(s.index, 0)));
        assert!(tx.push(&sample(5, &q)), "a read frees a slot");
        assert!(!tx.push(&sample(6, &[1.0])), "another joint count is refused");
    }

    #[test]
    fn a_samples_mocap_frames_ride_along_up_to_the_bound() {
        use crate::mocap::MocapFrame;
        let (mut tx, mut rx) = sample_queue(1, 4);
        let frames: Vec<MocapFrame> = (0..6)
            .map(|k| MocapFrame {
                capture_time_s: k as f64,
                pose: (k % 2 == 0).then(Pose::identity),
            })
            .collect();
        let q = [0.0];
        let mut s = sample(0, &q);
        s.frames = &frames[..3];
        assert!(tx.push(&s));
        s.frames = &frames;
        assert!(tx.push(&s));
        assert!(rx.pop(|s| {
            assert_eq!(s.frames.len(), 3);
            assert_eq!(s.frames[1].capture_time_s, 1.0);
            assert!(s.frames[1].pose.is_none() && s.frames[2].pose.is_some());
            assert_eq!(s.frames_cut, 0);
        }));
        assert!(rx.pop(|s| {
            assert_eq!(s.frames.len(), MAX_FRAMES_PER_SAMPLE);
            assert_eq!(s.frames_cut, 2);
        }));
    }
}
