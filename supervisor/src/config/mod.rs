//! The supervisor's configuration: an embedded default (`supervisor/default.toml`, equal to
//! `Config::default()`: a test pins the two together) that a user file overrides key by key.
//! Values deserialize straight into their types (clock, FTC rule, trajectory, gains preset, fdi
//! method, restart policy, process faults); an unknown key or value is an error that names the
//! key, and [`Config::validate`] holds every range check.
//!
//! fdi variants merge by name: a user file that declares `[fdi.variants.mine]` keeps the
//! built-in `manfis` and `observer`. A variant the user names replaces the built-in variant of
//! that name as a whole (a variant is a method or a command, never a mix of the two), and
//! `[fdi.variants.observer]` with `disabled = true` removes it.

mod sections;
#[cfg(test)]
mod tests;

pub use sections::*;

use controller::Gains;
use ftc::scenario::Scenario;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const DEFAULT_TOML: &str = include_str!("../../default.toml");

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub run: RunCfg,
    pub scenario: ScenarioCfg,
    pub controller: ControllerCfg,
    pub plant: PlantCfg,
    pub pinning: Pinning,
    pub fdi: FdiCfg,
    #[serde(default)]
    pub restart: RestartCfg,
}

/// A config error with the file it came from.
#[derive(Debug, thiserror::Error)]
#[error("config {source_name}: {message}")]
pub struct ConfigError {
    pub source_name: String,
    pub message: String,
}

/// Overrides `base` with `over` key by key; at `fdi.variants`, by variant name (see the module
/// doc).
fn merge(base: &mut toml::Table, over: toml::Table, path: &[&str]) {
    let variants = path == ["fdi", "variants"];
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) if !variants => {
                let mut p = path.to_vec();
                p.push(&k);
                merge(b, o, &p)
            }
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// toml reports the key of a bad value on a last line "in `a.b`": put it in front.
pub(crate) fn key_first(message: &str) -> String {
    let m = message.trim();
    match m.rsplit_once('\n') {
        Some((what, key)) if key.starts_with("in `") && key.ends_with('`') => {
            format!("{}: {}", &key[4..key.len() - 1], what.trim())
        }
        _ => m.to_string(),
    }
}

impl Config {
    pub fn embedded() -> Self {
        Self::from_toml_str(DEFAULT_TOML, "<embedded default>").expect("embedded default is valid")
    }

    /// Parses `text` over the embedded default and validates the result.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self, ConfigError> {
        let err = |message: String| ConfigError {
            source_name: source_name.to_string(),
            message,
        };
        let mut base: toml::Table = DEFAULT_TOML.parse().expect("embedded default parses");
        let user: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| err(e.to_string()))?;
        if user.contains_key("robot") {
            // Without this the file would fail on "unknown field `robot`", which reads as if
            // the section did not exist at all.
            return Err(err(
                "[robot] selects the n-joint (URDF) stack, which only `supervisor run --config` \
                 runs; this command drives the paper's two-joint stack"
                    .into(),
            ));
        }
        merge(&mut base, user, &[]);
        let mut cfg: Config = toml::Value::Table(base)
            .try_into()
            .map_err(|e: toml::de::Error| err(key_first(&e.to_string())))?;
        cfg.fdi.variants.retain(|_, v| !v.disabled);
        cfg.validate().map_err(err)?;
        Ok(cfg)
    }

    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            source_name: path.display().to_string(),
            message: format!("cannot read: {e}"),
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Every range and consistency check of a config, naming the key at fault.
    pub fn validate(&self) -> Result<(), String> {
        if !self.gains().is_valid() {
            return Err("controller gains must be finite and ≥ 0".into());
        }
        if let Some(p) = self.run.ftc_period {
            if !(p.is_finite() && p >= 0.01) {
                return Err(format!("run.ftc_period {p} must be ≥ 0.01 s"));
            }
        }
        if let Some(g) = &self.run.guard {
            g.validate().map_err(|e| format!("run.{e}"))?;
        }
        self.scenario().validate()?;
        self.validate_plant()?;
        self.validate_fdi()?;
        let cores = core_count();
        for (name, c) in [
            ("plant", self.pinning.plant),
            ("controller", self.pinning.controller),
            ("fdi", self.pinning.fdi),
            ("supervisor", self.pinning.supervisor),
        ] {
            if let Some(c) = c.filter(|c| *c >= cores) {
                return Err(format!(
                    "pinning.{name} = {c}, but this machine has cores 0..{}",
                    cores - 1
                ));
            }
        }
        Ok(())
    }

    fn validate_plant(&self) -> Result<(), String> {
        use plant::limits;
        let p = &self.plant;
        limits::uncertainty(p.uncertainty).map_err(|e| format!("plant.uncertainty {e}"))?;
        if !p.q0.iter().all(|v| v.is_finite()) {
            return Err("plant.q0 must be finite".into());
        }
        limits::substeps(p.substeps).map_err(|e| format!("plant.substeps {e}"))?;
        limits::budget_us(p.budget_us).map_err(|e| format!("plant.budget_us {e}"))
    }

    fn validate_fdi(&self) -> Result<(), String> {
        let active = self.fdi.active.as_str();
        if self.fdi_enabled() && !self.fdi.variants.contains_key(active) {
            return Err(format!(
                "fdi.active = '{active}' is not among fdi.variants ({})",
                self.variant_names()
            ));
        }
        for (name, v) in &self.fdi.variants {
            if name.len() > ipc_types::NAME_LEN {
                return Err(format!(
                    "fdi variant name '{name}' is longer than {} bytes",
                    ipc_types::NAME_LEN
                ));
            }
            match (&v.method, &v.command) {
                (Some(_), None) => {}
                (None, Some(c)) if !c.is_empty() => {}
                (None, Some(_)) => return Err(format!("fdi.variants.{name}.command is empty")),
                (Some(_), Some(_)) => {
                    return Err(format!(
                        "fdi.variants.{name} sets both method and command; choose one"
                    ))
                }
                (None, None) => {
                    return Err(format!("fdi.variants.{name} needs a method or a command"))
                }
            }
            if let Some(lie) = &v.lie {
                if v.command.is_some() {
                    return Err(format!(
                        "fdi.variants.{name}.lie is for the shipped fdi (a method); a command passes its own --lie"
                    ));
                }
                fdi::lie::Lie::parse(lie).map_err(|e| format!("fdi.variants.{name}.lie: {e}"))?;
            }
        }
        for s in &self.scenario.swaps {
            if !self.fdi.variants.contains_key(&s.to) {
                return Err(format!(
                    "scenario swap at {} s names fdi variant '{}', not among fdi.variants ({})",
                    s.time,
                    s.to,
                    self.variant_names()
                ));
            }
            if !(s.time.is_finite() && s.time >= 0.0) {
                return Err(format!("scenario swap time {} is not ≥ 0", s.time));
            }
        }
        Ok(())
    }

    pub fn variant_names(&self) -> String {
        self.fdi
            .variants
            .keys()
            .cloned()
            .collect::<Vec<_>>()
            .join(", ")
    }

    pub fn ftc_config(&self) -> ftc::FtcConfig {
        let mut f = ftc::FtcConfig::new(self.run.ftc, self.gains());
        f.period_s = self.run.ftc_period;
        f.guard = self.run.guard.map(|mut g| {
            // Unless configured, the monitor plans within the drive's limit of the plant.
            if g.torque_limit == [0.0; 2] {
                g.torque_limit = self.drive_torque_limit();
            }
            g
        });
        f
    }

    /// The plant's drive limit per joint (N·m; 0: none), from its profile.
    pub fn drive_torque_limit(&self) -> [f64; 2] {
        self.plant
            .profile
            .profile(self.plant.profile_seed)
            .actuator
            .torque_limit
    }

    /// The preset with the per-joint overrides.
    pub fn gains(&self) -> Gains {
        let c = &self.controller;
        let mut g = c.gains.gains();
        if let Some(v) = c.kp {
            g.kp = v;
        }
        if let Some(v) = c.ki {
            g.ki = v;
        }
        if let Some(v) = c.kv {
            g.kv = v;
        }
        g
    }

    pub fn scenario(&self) -> Scenario {
        Scenario {
            trajectory: self.scenario.trajectory,
            faults: self.scenario.faults.clone(),
            duration: self.run.duration,
        }
    }

    /// The in-process closed loop this config describes: what a lockstep run must equal.
    pub fn loop_config(&self) -> sim::LoopConfig {
        let p = &self.plant;
        sim::LoopConfig {
            plant: plant::PlantConfig {
                q0: p.q0,
                uncertainty_seed: self.run.seed,
                uncertainty_bound: p.uncertainty,
                substeps: p.substeps,
                profile: p.profile.profile(p.profile_seed),
                safety: plant::safety::SafetyPolicy {
                    hold_ticks: p.hold_ticks,
                    ..Default::default()
                },
                ..Default::default()
            },
            gains: self.gains(),
            ftc: self.ftc_config(),
            scenario: self.scenario(),
            lost_torques: Vec::new(),
        }
    }

    pub fn fdi_enabled(&self) -> bool {
        !matches!(self.fdi.active.as_str(), "" | "none")
    }
}

pub fn core_count() -> usize {
    node::rt::online_cores()
}
