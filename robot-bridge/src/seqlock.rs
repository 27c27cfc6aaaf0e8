//! A sequence lock over a few 64-bit words: one writer at a time, a reader that never blocks
//! (the loop), and no allocation. What the virtual force and the operator's samples cross
//! threads in.

use std::sync::atomic::{AtomicU64, Ordering};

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
        self.version.fetch_add(1, Ordering::AcqRel);
        for (w, v) in self.words.iter().zip(words) {
            w.store(v, Ordering::Relaxed);
        }
        self.version.fetch_add(1, Ordering::AcqRel);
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
            if self.version.load(Ordering::Acquire) == v0 {
                return Some(words);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reader_never_sees_a_torn_write() {
        let cell = std::sync::Arc::new(SeqCell::<3>::default());
        let writer = {
            let cell = cell.clone();
            std::thread::spawn(move || {
                for i in 0..200_000u64 {
                    cell.write([i, i, i]);
                }
            })
        };
        let mut seen = 0;
        while !writer.is_finished() {
            if let Some([a, b, c]) = cell.read() {
                assert!(a == b && b == c, "{a} {b} {c}");
                seen += 1;
            }
        }
        writer.join().unwrap();
        assert!(seen > 0);
        assert_eq!(cell.read(), Some([199_999; 3]));
    }
}
