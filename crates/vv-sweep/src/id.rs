//! Point ids: `name=value` for every axis, joined by `,` (`coeff.total_bits=24,pipelines=2`).
//! An id that would be longer than [`MAX_ID`] characters, or that holds a character unsafe in
//! a file name, keeps a readable prefix and ends in `~` and 8 hex digits of a 64-bit FNV-1a
//! hash of the full text. The id depends only on the names and value texts, so it is the same
//! on every machine and in every run.

/// Longest id kept as written.
pub const MAX_ID: usize = 64;

/// 64-bit FNV-1a of `bytes` (stable across platforms and Rust versions).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

fn safe(c: char) -> bool {
    c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-' | '+' | '=' | ',')
}

/// The id of a point from its (name, value text) pairs; `base` when there are none.
pub fn point_id(assignments: &[(String, String)]) -> String {
    if assignments.is_empty() {
        return "base".to_string();
    }
    let full: String = assignments
        .iter()
        .map(|(n, v)| format!("{n}={v}"))
        .collect::<Vec<_>>()
        .join(",");
    if full.len() <= MAX_ID && full.chars().all(safe) {
        return full;
    }
    let readable: String = full
        .chars()
        .map(|c| if safe(c) { c } else { '_' })
        .take(MAX_ID - 9)
        .collect();
    format!("{readable}~{:08x}", fnv1a(full.as_bytes()) as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn a(p: &[(&str, &str)]) -> Vec<(String, String)> {
        p.iter()
            .map(|(n, v)| (n.to_string(), v.to_string()))
            .collect()
    }

    #[test]
    fn short_ids_are_the_assignments() {
        assert_eq!(
            point_id(&a(&[("coeff.total_bits", "24"), ("pipelines", "2")])),
            "coeff.total_bits=24,pipelines=2"
        );
        assert_eq!(point_id(&[]), "base");
    }

    #[test]
    fn long_or_unsafe_ids_are_hashed_and_stable() {
        let x = point_id(&a(&[("recip_lut", "(index_bits: 6, entry_bits: 16)")]));
        assert!(x.starts_with("recip_lut=_index_bits__6"), "{x}");
        assert_eq!(x, "recip_lut=_index_bits__6,_entry_bits__16_~5be2c981");
        assert!(x.chars().all(|c| safe(c) || c == '~'));
        let long: Vec<(String, String)> = (0..10)
            .map(|i| (format!("axis{i}"), format!("{i}")))
            .collect();
        let y = point_id(&long);
        assert_eq!(y.len(), MAX_ID);
        assert_eq!(y, point_id(&long));
        assert_ne!(y, point_id(&long[..9]));
        // FNV-1a's published test vector.
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
    }
}
