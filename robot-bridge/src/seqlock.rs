//! A sequence lock over a few 64-bit words: one writer at a time, a reader that never blocks
//! (the loop), and no allocation. What the virtual force and the operator's samples cross
//! threads in.

use std::sync::atomic::{AtomicU64, Ordering, fence};

/// `N` words written together and read together.
#[derive(Debug)]
pub struct SeqCell<const N: usize> {
    version: AtomicU64,
    words: [AtomicU64; N],
}

impl<const N: usize> Default for SeqCell<N> {
    fn default() -> Self {
        Self {
            version: AtomicU64::new(0),
            words: std::array::from_fn(|_| AtomicU64::new(0)),
        }
    }
}

impl<const N: usize> SeqCell<N> {
    /// Writes all words (one writer at a time: the callers serialise their writers).
    pub fn write(&self, words: [u64; N]) {
        // The odd version is seen before any word (the release fence orders it before the
        // stores; a release operation alone would not order the stores after it, which a
        // weakly ordered CPU such as an ARM one could then show first).
        self.version.fetch_add(1, Ordering::Relaxed);
        fence(Ordering::Release);
        for (w, v) in self.words.iter().zip(words) {
            w.store(v, Ordering::Relaxed);
        }
        self.version.fetch_add(1, Ordering::Release);
    }

    /// A writer stopped half-way (preempted after it made the version odd): for tests of
    /// what readers do meanwhile. The next [`SeqCell::write`] completes normally.
    #[cfg(test)]
    pub(crate) fn begin_write_for_test(&self) {
        self.version.fetch_add(1, Ordering::Relaxed);
    }

    /// A consistent copy of the words, or none if a write kept overlapping eight tries (the
    /// next period reads it).
    pub fn read(&self) -> Option<[u64; N]> {
        for _ in 0..8 {
            let v0 = self.version.load(Ordering::Acquire);
            if v0 % 2 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let words = std::array::from_fn(|i| self.words[i].load(Ordering::Relaxed));
            // The words are read before the version is read again (an acquire load would
            // not keep the loads before it from moving past it).
            fence(Ordering::Acquire);
            if self.version.load(Ordering::Relaxed) == v0 {
                return Some(words);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reader beside a writer that writes until the reader has seen 100 different values,
    /// each whole: however the host schedules the two threads, the reads overlap the writes.
    #[test]
    fn a_reader_never_sees_a_torn_write() {
        use std::sync::atomic::AtomicBool;
        let cell = std::sync::Arc::new(SeqCell::<3>::default());
        let done = std::sync::Arc::new(AtomicBool::new(false));
        let writer = {
            let (cell, done) = (cell.clone(), done.clone());
            std::thread::spawn(move || {
                let mut i = 0u64;
                while !done.load(Ordering::Acquire) {
                    i += 1;
                    cell.write([i, i, i]);
                }
                i
            })
        };
        let (mut distinct, mut last) = (0, 0);
        while distinct < 100 {
            if let Some([a, b, c]) = cell.read() {
                assert!(a == b && b == c, "{a} {b} {c}");
                assert!(a >= last, "{a} read after {last}");
                distinct += usize::from(a != last);
                last = a;
            }
        }
        done.store(true, Ordering::Release);
        let written = writer.join().unwrap();
        assert_eq!(cell.read(), Some([written; 3]));
    }
}
