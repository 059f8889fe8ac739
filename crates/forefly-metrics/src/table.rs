//! Markdown tables comparing several reports (policies, ablation variants),
//! the Full subset of each group.

use std::fmt::Write;

use crate::report::{Group, Report, Subset};

/// The groups of a comparison, in order.
const GROUPS: [Group; 4] = [
    Group::Seen,
    Group::UnseenMap,
    Group::UnseenObject,
    Group::Unseen,
];

/// `key` of the Full subset of `group`, two decimals; `–` where the group
/// has no episode.
pub fn cell(report: &Report, group: Group, key: &str) -> String {
    report
        .value(group, Subset::Full, key)
        .map_or("–".to_string(), |x| format!("{x:.2}"))
}

/// One row per (report, group): `| Policy | Split | n | NE | SR | OSR | SPL |`
/// of the Full subsets, groups seen, unseen_map, unseen_object, unseen.
pub fn policy_table(rows: &[(&str, &Report)]) -> String {
    let mut s = String::from(
        "| Policy | Split | n | NE↓ (m) | SR↑ (%) | OSR↑ (%) | SPL↑ (%) |\n|---|---|---:|---:|---:|---:|---:|\n",
    );
    for (name, report) in rows {
        for g in GROUPS {
            let _ = writeln!(
                s,
                "| {name} | {} | {} | {} | {} | {} | {} |",
                g.as_str(),
                report.get(g, Subset::Full).n,
                cell(report, g, "ne"),
                cell(report, g, "sr"),
                cell(report, g, "osr"),
                cell(report, g, "spl")
            );
        }
    }
    s
}

/// One row per (report, group) of outcome reports
/// ([`crate::outcome_metrics`]): `| Policy | Split | n | success | stopped far
/// | collided | timed out |`, percent of the group's episodes.
pub fn outcome_table(rows: &[(&str, &Report)]) -> String {
    let mut s = String::from(
        "| Policy | Split | n | success (%) | stopped far (%) | collided (%) | timed out (%) |\n|---|---|---:|---:|---:|---:|---:|\n",
    );
    for (name, report) in rows {
        for g in GROUPS {
            let _ = writeln!(
                s,
                "| {name} | {} | {} | {} | {} | {} | {} |",
                g.as_str(),
                report.get(g, Subset::Full).n,
                cell(report, g, "success"),
                cell(report, g, "stopped_far"),
                cell(report, g, "collided"),
                cell(report, g, "timed_out")
            );
        }
    }
    s
}

/// One row per report: NE, SR, OSR and SPL of seen, then of unseen (the
/// layout of the paper's ablation tables).
pub fn variant_table(rows: &[(&str, &Report)]) -> String {
    let mut s = String::from(
        "| Variant | Seen NE↓ | Seen SR↑ | Seen OSR↑ | Seen SPL↑ | Unseen NE↓ | Unseen SR↑ | Unseen OSR↑ | Unseen SPL↑ |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for (label, r) in rows {
        let _ = write!(s, "| {label} |");
        for g in [Group::Seen, Group::Unseen] {
            for k in ["ne", "sr", "osr", "spl"] {
                let _ = write!(s, " {} |", cell(r, g, k));
            }
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Episode, Evaluation, Point3, Protocol, Split};

    fn report() -> Report {
        let mut e = Evaluation::new(Protocol::default()).expect("protocol");
        e.add(&Episode {
            id: "a".into(),
            split: Split::Seen,
            gt_path: vec![Point3::origin(), Point3::new(100.0, 0.0, 0.0)],
            target: Point3::new(100.0, 0.0, 0.0),
            path: vec![Point3::origin(), Point3::new(90.0, 0.0, 0.0)],
            stopped: true,
            collided: false,
        })
        .expect("valid");
        e.report()
    }

    #[test]
    fn tables_show_values_and_dashes_for_empty_groups() {
        let r = report();
        let t = policy_table(&[("p", &r)]);
        assert!(t.contains("| p | seen | 1 | 10.00 | 100.00 |"), "{t}");
        assert!(t.contains("| p | unseen_map | 0 | – | – | – | – |"), "{t}");
        let mut e = Evaluation::with_metrics(Protocol::default(), crate::outcome_metrics())
            .expect("protocol");
        e.add(&Episode {
            id: "b".into(),
            split: Split::UnseenMap,
            gt_path: vec![Point3::origin(), Point3::new(100.0, 0.0, 0.0)],
            target: Point3::new(100.0, 0.0, 0.0),
            path: vec![Point3::origin()],
            stopped: false,
            collided: true,
        })
        .expect("valid");
        let o = outcome_table(&[("p", &e.report())]);
        assert!(
            o.contains("| p | unseen_map | 1 | 0.00 | 0.00 | 100.00 | 0.00 |"),
            "{o}"
        );
        let v = variant_table(&[("v", &r)]);
        assert!(v.contains("| v | 10.00 | 100.00 |"), "{v}");
        assert!(v.trim_end().ends_with("| – | – | – | – |"), "{v}");
    }
}
