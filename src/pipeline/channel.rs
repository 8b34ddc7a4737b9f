//! Bounded channels that never block the producer: when full, the *oldest* item is
//! dropped to make room for the newest (and counted). A camera must never stall on a
//! slow detector; the detector wants the newest frame, not a backlog.
//!
//! Built on `crossbeam_channel::bounded` (lock-free ring buffer): the producer holds a
//! receiver clone so it can pop the oldest item itself when a send finds the channel
//! full. A bounded crossbeam channel allocates its ring once, so sending does not
//! allocate.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TryRecvError, TrySendError};

/// Creates a drop-oldest channel holding at most `capacity` items (at least 1).
pub fn drop_oldest<T>(capacity: usize) -> (DropOldestSender<T>, DropOldestReceiver<T>) {
    let (tx, rx) = crossbeam_channel::bounded(capacity.max(1));
    let dropped = Arc::new(AtomicU64::new(0));
    let consumer_alive = Arc::new(AtomicBool::new(true));
    (
        DropOldestSender {
            tx,
            evict: rx.clone(),
            dropped: Arc::clone(&dropped),
            consumer_alive: Arc::clone(&consumer_alive),
        },
        DropOldestReceiver {
            rx,
            dropped,
            consumer_alive,
        },
    )
}

/// The producing end.
pub struct DropOldestSender<T> {
    tx: Sender<T>,
    evict: Receiver<T>,
    dropped: Arc<AtomicU64>,
    consumer_alive: Arc<AtomicBool>,
}

impl<T> Clone for DropOldestSender<T> {
    fn clone(&self) -> Self {
        DropOldestSender {
            tx: self.tx.clone(),
            evict: self.evict.clone(),
            dropped: Arc::clone(&self.dropped),
            consumer_alive: Arc::clone(&self.consumer_alive),
        }
    }
}

/// The consumer has gone away.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("the receiving side of the channel is gone")]
pub struct Disconnected;

impl<T> DropOldestSender<T> {
    /// Sends `item`, dropping the oldest queued item if the channel is full. Never blocks.
    pub fn send(&self, mut item: T) -> Result<(), Disconnected> {
        // The sender's own eviction handle keeps the channel open, so the consumer's
        // liveness is tracked separately.
        if !self.consumer_alive.load(Ordering::Relaxed) {
            return Err(Disconnected);
        }
        loop {
            match self.tx.try_send(item) {
                Ok(()) => return Ok(()),
                Err(TrySendError::Disconnected(_)) => return Err(Disconnected),
                Err(TrySendError::Full(back)) => {
                    item = back;
                    if self.evict.try_recv().is_ok() {
                        self.dropped.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
        }
    }

    /// Items dropped so far because the channel was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// The consuming end.
pub struct DropOldestReceiver<T> {
    rx: Receiver<T>,
    dropped: Arc<AtomicU64>,
    consumer_alive: Arc<AtomicBool>,
}

impl<T> Drop for DropOldestReceiver<T> {
    fn drop(&mut self) {
        self.consumer_alive.store(false, Ordering::Relaxed);
    }
}

impl<T> DropOldestReceiver<T> {
    /// Waits up to `timeout` for an item. `Ok(None)` on timeout, `Err` when every sender is gone.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<T>, Disconnected> {
        match self.rx.recv_timeout(timeout) {
            Ok(v) => Ok(Some(v)),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => Err(Disconnected),
        }
    }

    /// An item if one is queued.
    pub fn try_recv(&self) -> Result<Option<T>, Disconnected> {
        match self.rx.try_recv() {
            Ok(v) => Ok(Some(v)),
            Err(TryRecvError::Empty) => Ok(None),
            Err(TryRecvError::Disconnected) => Err(Disconnected),
        }
    }

    /// The newest queued item, discarding older ones (counted as dropped).
    pub fn latest(&self) -> Result<Option<T>, Disconnected> {
        let mut newest = self.try_recv()?;
        while let Some(v) = self.try_recv()? {
            if newest.is_some() {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
            newest = Some(v);
        }
        Ok(newest)
    }

    /// Items dropped so far (full channel, or skipped by [`latest`](Self::latest)).
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_channel_drops_the_oldest_and_counts() {
        let (tx, rx) = drop_oldest(2);
        for i in 0..5 {
            tx.send(i).expect("connected");
        }
        assert_eq!(tx.dropped(), 3);
        assert_eq!(rx.try_recv(), Ok(Some(3)));
        assert_eq!(rx.try_recv(), Ok(Some(4)));
        assert_eq!(rx.try_recv(), Ok(None));
    }

    #[test]
    fn latest_skips_the_backlog() {
        let (tx, rx) = drop_oldest(8);
        for i in 0..4 {
            tx.send(i).expect("connected");
        }
        assert_eq!(rx.latest(), Ok(Some(3)));
        assert_eq!(rx.dropped(), 3);
    }

    #[test]
    fn a_producer_never_blocks_on_a_slow_consumer() {
        let (tx, rx) = drop_oldest(4);
        let producer = std::thread::spawn(move || {
            for i in 0..100_000u32 {
                tx.send(i).expect("connected");
            }
            tx.dropped()
        });
        let dropped = producer.join().expect("producer");
        let mut got = Vec::new();
        while let Ok(Some(v)) = rx.try_recv() {
            got.push(v);
        }
        assert!(got.len() <= 4 && got.last() == Some(&99_999), "{got:?}");
        assert_eq!(dropped as usize + got.len(), 100_000);
    }

    #[test]
    fn disconnection_is_reported() {
        let (tx, rx) = drop_oldest::<u8>(1);
        assert_eq!(tx.send(1), Ok(()));
        drop(rx);
        assert_eq!(tx.send(2), Err(Disconnected));
        let (tx2, rx2) = drop_oldest::<u8>(1);
        drop(tx2);
        assert_eq!(rx2.try_recv(), Err(Disconnected));
    }
}
