//! A byte-level mutator in the manner of AFL's havoc stage, with a few text-aware steps:
//! numbers replaced by boundary values, lines duplicated, dropped or swapped, tokens of the
//! formats inserted, and splices with other corpus entries.

use rand::rngs::StdRng;
use rand::Rng;

/// The longest input tried, in bytes.
pub const MAX_LEN: usize = 64 * 1024;

/// Numbers at the edges of what parsers and sizes accept.
const NUMBERS: &[&str] = &[
    "0",
    "-0",
    "1",
    "-1",
    "2",
    "0.5",
    "1e308",
    "-1e308",
    "1e-320",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "4294967295",
    "4294967296",
    "9223372036854775807",
    "18446744073709551616",
    "1e9",
    "1e12",
    "-1e-9",
    "3.141592653589793",
    "99999999999999999999999999999",
];

/// Tokens of the formats (g2o tags, JSON and TOML syntax, a byte-order mark, a long value).
const TOKENS: &[&str] = &[
    "VERTEX_SE2",
    "VERTEX_SE3:QUAT",
    "EDGE_SE2",
    "EDGE_SE3:QUAT",
    "EDGE2",
    "EDGE3",
    "VERTEX2",
    "VERTEX3",
    "PRIOR_SE2",
    "EDGE_RANGE",
    "EQUIV",
    "#",
    "\u{feff}",
    "\"",
    "{",
    "}",
    "[",
    "]",
    ",",
    ":",
    "=",
    "null",
    "true",
    "[]",
    "{}",
    "\n",
    " ",
    "\t",
    "\"id\": 1,",
    "[[",
    "]]",
];

fn pos(rng: &mut StdRng, len: usize) -> usize {
    rng.random_range(0..=len)
}

fn number_span(b: &[u8], at: usize) -> (usize, usize) {
    let is_num = |c: u8| c.is_ascii_digit() || b"+-.eE".contains(&c);
    let (mut s, mut e) = (at.min(b.len()), at.min(b.len()));
    while s > 0 && is_num(b[s - 1]) {
        s -= 1;
    }
    while e < b.len() && is_num(b[e]) {
        e += 1;
    }
    (s, e)
}

fn line_spans(b: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut start = 0;
    for (i, &c) in b.iter().enumerate() {
        if c == b'\n' {
            spans.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < b.len() {
        spans.push((start, b.len()));
    }
    spans
}

/// One to eight random edits of `input`; `other` is a corpus entry for splicing.
pub fn mutate(rng: &mut StdRng, input: &[u8], other: &[u8]) -> Vec<u8> {
    let mut b = input.to_vec();
    for _ in 0..rng.random_range(1..=8) {
        let len = b.len();
        match rng.random_range(0..11) {
            0 if len > 0 => {
                let i = rng.random_range(0..len);
                b[i] ^= 1 << rng.random_range(0..8);
            }
            1 if len > 0 => {
                let i = rng.random_range(0..len);
                b[i] = *b" \n-.e0x\"{[,#\xef\xff\x00"
                    .get(rng.random_range(0..16))
                    .unwrap_or(&0);
            }
            2 => {
                let at = pos(rng, len);
                let n = rng.random_range(1..=8);
                let bytes: Vec<u8> = (0..n).map(|_| rng.random()).collect();
                b.splice(at..at, bytes);
            }
            3 if len > 0 => {
                let at = rng.random_range(0..len);
                let end = (at + rng.random_range(1..=32)).min(len);
                b.drain(at..end);
            }
            4 if len > 0 => {
                let at = rng.random_range(0..len);
                let end = (at + rng.random_range(1..=64)).min(len);
                let copy = b[at..end].to_vec();
                let to = pos(rng, len);
                b.splice(to..to, copy);
            }
            5 => {
                let (s, e) = number_span(&b, pos(rng, len));
                let n = NUMBERS[rng.random_range(0..NUMBERS.len())];
                b.splice(s..e, n.bytes());
            }
            6 | 7 => {
                let lines = line_spans(&b);
                if lines.is_empty() {
                    continue;
                }
                let (s, e) = lines[rng.random_range(0..lines.len())];
                let line = b[s..e].to_vec();
                match rng.random_range(0..3) {
                    0 => {
                        b.splice(e..e, line);
                    }
                    1 => {
                        b.drain(s..e);
                    }
                    _ => {
                        let (s2, e2) = lines[rng.random_range(0..lines.len())];
                        if s2 >= e {
                            let second = b[s2..e2].to_vec();
                            b.splice(s2..e2, line);
                            b.splice(s..e, second);
                        }
                    }
                }
            }
            8 if !other.is_empty() => {
                let at = pos(rng, len);
                let from = rng.random_range(0..other.len());
                b.truncate(at);
                b.extend_from_slice(&other[from..]);
            }
            9 => {
                let at = pos(rng, len);
                let t = TOKENS[rng.random_range(0..TOKENS.len())];
                b.splice(at..at, t.bytes());
            }
            _ => {
                let at = pos(rng, len);
                let n = rng.random_range(1..4000);
                b.splice(at..at, std::iter::repeat_n(b'9', n));
            }
        }
    }
    b.truncate(MAX_LEN);
    b
}
