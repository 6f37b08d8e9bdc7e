//! Every statistic a unit declares is in docs/REPORTS.md, and every parameter a unit
//! declares is in docs/ARCHITECTURES.md: the list in the code is the one the docs must follow.

mod support;
use support::root;

#[test]
fn every_declared_statistic_is_documented() {
    let doc = std::fs::read_to_string(root().join("docs/REPORTS.md")).unwrap();
    for (unit, stats) in vv_cycle::DECLARED_STATS {
        assert!(!stats.is_empty(), "{unit} declares no statistic");
        for s in stats {
            let row = format!("| {unit} | `{}` | {} |", s.name, s.unit);
            assert!(
                doc.contains(&row),
                "docs/REPORTS.md lacks the row `{row} …` for {unit}.{}: {}",
                s.name,
                s.description
            );
        }
    }
}

#[test]
fn every_declared_parameter_is_documented() {
    let doc = std::fs::read_to_string(root().join("docs/ARCHITECTURES.md")).unwrap();
    for (unit, fields) in vv_pipeline::timing::UnitsConfig::SECTIONS {
        for f in fields {
            let row = format!("| `units.{unit}.{}` | ", f.name);
            assert!(
                doc.contains(&row),
                "docs/ARCHITECTURES.md lacks `units.{unit}.{}` ({})",
                f.name,
                f.doc
            );
        }
    }
}
