//! The Pareto front: the points no other point dominates. A point dominates another when it is
//! at least as good in every objective and better in one; points with equal objectives do not
//! dominate each other, so ties are all on the front.

use crate::file::Sense;

/// Whether `a` dominates `b` under `senses`.
pub fn dominates(a: &[f64], b: &[f64], senses: &[Sense]) -> bool {
    let mut better = false;
    for ((x, y), s) in a.iter().zip(b).zip(senses) {
        let (x, y) = match s {
            Sense::Min => (*x, *y),
            Sense::Max => (-*x, -*y),
        };
        if x > y {
            return false;
        }
        if x < y {
            better = true;
        }
    }
    better
}

/// The indices of the non-dominated rows, in input order. A row with a NaN (a failed point,
/// a missing value) is never on the front and dominates nothing.
pub fn front(rows: &[Vec<f64>], senses: &[Sense]) -> Vec<usize> {
    let ok = |r: &Vec<f64>| r.len() == senses.len() && r.iter().all(|v| !v.is_nan());
    (0..rows.len())
        .filter(|&i| ok(&rows[i]))
        .filter(|&i| {
            !(0..rows.len())
                .any(|j| j != i && ok(&rows[j]) && dominates(&rows[j], &rows[i], senses))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use Sense::{Max, Min};

    #[test]
    fn a_hand_made_table() {
        // (cycles: min, psnr: max)
        let rows = vec![
            vec![100.0, 30.0],          // 0: front (fastest)
            vec![200.0, 40.0],          // 1: front
            vec![250.0, 35.0],          // 2: dominated by 1
            vec![300.0, 50.0],          // 3: front (best psnr)
            vec![200.0, 40.0],          // 4: tie with 1: front too
            vec![100.0, 20.0],          // 5: dominated by 0 (equal cycles, worse psnr)
            vec![f64::NAN, 99.0],       // 6: failed: never on the front
            vec![400.0, f64::INFINITY], // 7: psnr null (equal images): front
        ];
        assert_eq!(front(&rows, &[Min, Max]), vec![0, 1, 3, 4, 7]);
    }

    #[test]
    fn single_point_and_empty_tables() {
        assert_eq!(front(&[vec![5.0, 1.0]], &[Min, Min]), vec![0]);
        assert_eq!(front(&[], &[Min]), Vec::<usize>::new());
        assert_eq!(front(&[vec![f64::NAN]], &[Min]), Vec::<usize>::new());
    }

    #[test]
    fn three_objectives_and_identical_rows() {
        let rows = vec![
            vec![1.0, 1.0, 1.0],
            vec![1.0, 1.0, 1.0],
            vec![2.0, 0.5, 1.0],
        ];
        assert_eq!(front(&rows, &[Min, Min, Min]), vec![0, 1, 2]);
        assert_eq!(front(&rows, &[Min, Max, Min]), vec![0, 1]);
        assert!(dominates(&[1.0, 2.0], &[1.0, 3.0], &[Min, Min]));
        assert!(!dominates(&[1.0, 3.0], &[1.0, 3.0], &[Min, Min]));
    }
}
