//! A deterministic mutation fuzzer: the in-tree stand-in for libFuzzer.
//!
//! [`Mutator`] edits a byte string with the moves libFuzzer's default mutator
//! makes — bit flips, bytes and little-endian integers set to boundary values,
//! small additions, ASCII number tokens, deletions, duplications, truncations
//! and splices from another input — driven by a xorshift64* generator from a
//! fixed seed, so a run is the same on every machine and a failure reproduces
//! from its seed and execution number. [`campaign`] runs a target on mutants of
//! its seeds for a fixed number of executions; inputs the target accepted join a
//! small pool that later mutants start from, so mutations stack on inputs that
//! still parse (the only feedback there is without coverage instrumentation).

/// Boundary bytes: zeros, sign bits, and the characters text formats split on.
const BYTES: [u8; 20] =
    [0, 1, 0x7f, 0x80, 0xfe, 0xff, b'\n', b' ', b'-', b'.', b'e', b'0', b'9', b'"', b'[', b']', b'{', b'=', b'#', b'/'];

/// Boundary integers, written as 2, 4 or 8 little-endian bytes.
const INTEGERS: [u64; 12] =
    [0, 1, 2, 0x7f, 0xff, 0xffff, 0x1_0000, 0x7fff_ffff, 0x8000_0000, 0xffff_ffff, 0x1_0000_0000, u64::MAX];

/// Number tokens for text formats.
const TOKENS: [&str; 14] = [
    "-1",
    "0",
    "1e308",
    "-1e-320",
    "nan",
    "inf",
    "-inf",
    "4294967296",
    "99999999999999999999",
    "0.5",
    "2147483648",
    "18446744073709551615",
    "1_000",
    "+",
];

/// A seeded byte-string mutator (see the module doc).
#[derive(Clone, Debug)]
pub struct Mutator {
    state: u64,
}

impl Mutator {
    pub fn new(seed: u64) -> Mutator {
        // Any seed, zero included, gives a non-zero state.
        Mutator { state: seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1 }
    }

    /// The next 64 random bits (xorshift64*).
    pub fn next_u64(&mut self) -> u64 {
        self.state ^= self.state >> 12;
        self.state ^= self.state << 25;
        self.state ^= self.state >> 27;
        self.state.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    /// A number in `0..n` (0 when `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 { 0 } else { (self.next_u64() % n as u64) as usize }
    }

    /// A position in `data`, more often near its start (headers live there).
    fn position(&mut self, len: usize) -> usize {
        if len == 0 {
            return 0;
        }
        if self.below(4) == 0 { self.below(len.min(256)) } else { self.below(len) }
    }

    /// Applies one to four mutations to `data`, keeping it at most `max_len`
    /// bytes; `others` are the inputs a splice may take bytes from.
    pub fn mutate(&mut self, data: &mut Vec<u8>, others: &[Vec<u8>], max_len: usize) {
        for _ in 0..=self.below(4) {
            self.mutate_once(data, others);
        }
        data.truncate(max_len);
    }

    fn mutate_once(&mut self, data: &mut Vec<u8>, others: &[Vec<u8>]) {
        let len = data.len();
        match self.below(11) {
            0 if len > 0 => {
                let at = self.position(len);
                data[at] ^= 1 << self.below(8);
            }
            1 if len > 0 => {
                let at = self.position(len);
                data[at] = BYTES[self.below(BYTES.len())];
            }
            2 if len > 0 => {
                let at = self.position(len);
                data[at] = self.next_u64() as u8;
            }
            3 => {
                let width = [2, 4, 8][self.below(3)];
                let mut v = INTEGERS[self.below(INTEGERS.len())];
                if self.below(4) == 0 {
                    v = v.wrapping_neg();
                }
                let at = self.position(len.saturating_sub(width - 1));
                let bytes = v.to_le_bytes();
                for (k, b) in bytes[..width].iter().enumerate() {
                    if let Some(slot) = data.get_mut(at + k) {
                        *slot = *b;
                    }
                }
            }
            4 if len > 0 => {
                let at = self.position(len);
                let delta = 1 + self.below(35) as u8;
                data[at] = if self.below(2) == 0 { data[at].wrapping_add(delta) } else { data[at].wrapping_sub(delta) };
            }
            5 => {
                let at = self.position(len + 1).min(len);
                let token = TOKENS[self.below(TOKENS.len())].as_bytes();
                data.splice(at..at, token.iter().copied());
            }
            6 if len > 0 => {
                let at = self.position(len);
                let most = if self.below(4) == 0 { len } else { 16 };
                let n = 1 + self.below((len - at).min(most));
                data.drain(at..at + n);
            }
            7 if len > 0 => {
                let from = self.position(len);
                let n = 1 + self.below((len - from).min(64));
                let copy = data[from..from + n].to_vec();
                let to = self.below(len + 1);
                data.splice(to..to, copy);
            }
            8 => {
                let cut = self.below(len + 1);
                data.truncate(cut);
            }
            9 if !others.is_empty() => {
                let other = &others[self.below(others.len())];
                if other.is_empty() {
                    return;
                }
                let from = self.below(other.len());
                let n = 1 + self.below((other.len() - from).min(256));
                let at = self.below(len + 1);
                let end = if self.below(2) == 0 { (at + n).min(len) } else { at };
                data.splice(at..end, other[from..from + n].iter().copied());
            }
            _ if len > 0 => {
                // Copy bytes over others inside the input (a field moved).
                let from = self.position(len);
                let to = self.position(len);
                let n = 1 + self.below((len - from.max(to)).min(8));
                data.copy_within(from..from + n, to);
            }
            _ => data.push(self.next_u64() as u8),
        }
    }
}

/// What a [`campaign`] ran.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Campaign {
    pub executions: u64,
    /// Executions whose input the target accepted.
    pub accepted: u64,
}

/// Runs `target` on every seed, then on `executions` mutants in all (seeds
/// included), from the generator seeded with `seed`; inputs are cut to
/// `max_len` bytes. `target` returns whether it accepted the input. A panic in
/// `target` is not caught: it is the finding, and `on_input` (called before
/// each execution with its number and input) lets the caller report which input
/// it was.
pub fn campaign(
    seeds: &[Vec<u8>],
    executions: u64,
    seed: u64,
    max_len: usize,
    mut on_input: impl FnMut(u64, &[u8]),
    mut target: impl FnMut(&[u8]) -> bool,
) -> Campaign {
    const POOL: usize = 64;
    let mut rng = Mutator::new(seed);
    let mut pool: Vec<Vec<u8>> = Vec::new();
    let mut out = Campaign::default();
    let mut input = Vec::new();
    while out.executions < executions {
        let n = out.executions as usize;
        input.clear();
        if n < seeds.len() {
            input.extend_from_slice(&seeds[n]);
        } else {
            let from_pool = !pool.is_empty() && rng.below(2) == 0;
            let base: &[u8] = match (from_pool, seeds.is_empty()) {
                (true, _) => &pool[rng.below(pool.len())],
                (false, true) => &[],
                (false, false) => &seeds[rng.below(seeds.len())],
            };
            input.extend_from_slice(base);
            rng.mutate(&mut input, seeds, max_len);
        }
        on_input(out.executions, &input);
        let accepted = target(&input);
        out.executions += 1;
        if accepted {
            out.accepted += 1;
            if n >= seeds.len() {
                if pool.len() < POOL {
                    pool.push(input.clone());
                } else {
                    let slot = rng.below(POOL);
                    pool[slot].clone_from(&input);
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mutants_are_deterministic_bounded_and_varied() {
        let seed = b"version 2.0\nnumStrands 4\n".to_vec();
        let run = |s| {
            let mut m = Mutator::new(s);
            (0..200)
                .map(|_| {
                    let mut d = seed.clone();
                    m.mutate(&mut d, std::slice::from_ref(&seed), 40);
                    d
                })
                .collect::<Vec<_>>()
        };
        let (a, b) = (run(7), run(7));
        assert_eq!(a, b, "same seed, same mutants");
        assert_ne!(a, run(8));
        assert!(a.iter().all(|d| d.len() <= 40));
        let distinct: std::collections::HashSet<_> = a.iter().collect();
        assert!(distinct.len() > 150, "{} distinct mutants of 200", distinct.len());
        assert!(a.iter().any(|d| d.len() < seed.len()) && a.iter().any(|d| d.len() > seed.len()));
    }

    #[test]
    fn a_campaign_runs_every_seed_then_mutants() {
        let seeds = vec![b"ab".to_vec(), b"cd".to_vec()];
        let mut seen = Vec::new();
        let c = campaign(&seeds, 50, 1, 16, |_, d| seen.push(d.to_vec()), |d| d.len() % 2 == 0);
        assert_eq!(c.executions, 50);
        assert_eq!(&seen[..2], &seeds[..]);
        assert_eq!(c.accepted, seen.iter().filter(|d| d.len() % 2 == 0).count() as u64);
        // No seeds, or an empty one: mutants grow from nothing.
        assert_eq!(campaign(&[], 10, 1, 16, |_, _| {}, |_| true).executions, 10);
        assert_eq!(campaign(&[Vec::new()], 10, 1, 16, |_, _| {}, |_| true).executions, 10);
    }
}
