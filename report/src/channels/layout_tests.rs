//! The channels against what documents and uses them: docs/INTERFACES.md and the shipped
//! Foxglove layout.

use super::*;

/// docs/INTERFACES.md lists the channels for users of Foxglove and of the MCAP: it must be
/// these tables.
#[test]
fn the_documented_channels_are_the_tables() {
    let doc = include_str!("../../../docs/INTERFACES.md").replace("\n  ", " ");
    if std::env::var_os("PRINT_CHANNEL_DOC").is_some() {
        println!("{}", doc_lines().join("\n"));
    }
    for line in doc_lines() {
        assert_eq!(
            doc.matches(&line).count(),
            1,
            "docs/INTERFACES.md must list this channel exactly once:\n{line}"
        );
    }
}

/// Every series of the shipped Foxglove layout (docs/foxglove/ftc-layout.json) names a
/// channel and a field that exist, so the layout cannot drift from the schemas.
#[test]
fn the_foxglove_layout_plots_only_fields_that_exist() {
    let layout: serde_json::Value =
        serde_json::from_str(include_str!("../../../docs/foxglove/ftc-layout.json")).unwrap();
    let known: Vec<(&str, Vec<String>)> = vec![
        (STATE.topic, STATE.paths()),
        (TORQUE.topic, TORQUE.paths()),
        (FDI.topic, FDI.paths()),
        (GAINS.topic, GAINS.paths()),
        (FAULTS.topic, FAULTS.paths()),
        (TIMING.topic, TIMING.paths()),
        (BANDS.topic, BANDS.paths()),
        (EVENTS.topic, EVENTS.paths()),
    ];
    let mut n = 0;
    for (id, panel) in layout["configById"].as_object().unwrap() {
        for s in panel["paths"].as_array().into_iter().flatten() {
            let v = s["value"].as_str().unwrap();
            let (topic, field) = v.split_at(v.find('.').unwrap());
            let paths = &known
                .iter()
                .find(|(t, _)| *t == topic)
                .unwrap_or_else(|| panic!("{id}: no channel {topic}"))
                .1;
            assert!(paths.iter().any(|p| *p == field[1..]), "{id}: {v}");
            n += 1;
        }
        if let Some(t) = panel.get("topicPath").and_then(|t| t.as_str()) {
            assert!(known.iter().any(|(k, _)| *k == t), "{id}: {t}");
        }
    }
    assert!(n >= 30, "{n} series");
}
