//! Wait-free single-slot handoff between a slow writer (planner) and the 1 kHz
//! reader (control loop), or back (loop statistics to the logger).
//!
//! A thin naming layer over `triple_buffer` (a triple buffer: the writer never
//! waits for the reader, the reader always gets the newest complete value, and
//! neither allocates after construction). The reader sees each value whole, never
//! half-written.

use triple_buffer::{Input, Output, TripleBuffer};

/// Creates a handoff holding `initial` until the first write.
pub fn handoff<T: Clone + Send>(initial: T) -> (HandoffWriter<T>, HandoffReader<T>) {
    let (input, output) = TripleBuffer::new(&initial).split();
    (HandoffWriter { input }, HandoffReader { output })
}

/// The writing end (one thread).
pub struct HandoffWriter<T: Send> {
    input: Input<T>,
}

impl<T: Send> HandoffWriter<T> {
    /// Publishes `value`, replacing any value not yet read. Wait-free.
    pub fn write(&mut self, value: T) {
        self.input.write(value);
    }
}

/// The reading end (one thread).
pub struct HandoffReader<T: Send> {
    output: Output<T>,
}

impl<T: Send> HandoffReader<T> {
    /// The newest published value. Wait-free, no allocation.
    pub fn read(&mut self) -> &T {
        self.output.read()
    }
    /// True when a value was written since the last `read`.
    pub fn has_update(&self) -> bool {
        self.output.updated()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reader_sees_initial_then_newest() {
        let (mut w, mut r) = handoff(1u32);
        assert_eq!(*r.read(), 1);
        w.write(2);
        w.write(3);
        assert!(r.has_update());
        assert_eq!(*r.read(), 3);
        assert!(!r.has_update());
    }

    #[test]
    fn values_cross_threads_whole() {
        let (mut w, mut r) = handoff([0u64; 16]);
        let writer = std::thread::spawn(move || {
            for i in 1..=20_000u64 {
                w.write([i; 16]);
            }
        });
        let mut last = 0;
        while last < 20_000 {
            let v = *r.read();
            assert!(v.iter().all(|&x| x == v[0]), "torn value {v:?}");
            assert!(v[0] >= last, "went backwards");
            last = v[0];
        }
        writer.join().expect("writer thread");
    }
}
