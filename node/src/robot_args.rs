//! Which robot a process drives: the same options on the supervisor's `robot` commands and on
//! the n-joint plant and controller, so that the supervisor hands its own to its children and
//! every process of a run loads the same model.

use anyhow::bail;
use robot::{Options, Robot};
use std::path::PathBuf;

#[derive(Debug, Clone, clap::Args)]
pub struct ModelArgs {
    /// A URDF file.
    #[arg(
        long,
        value_name = "FILE",
        conflicts_with = "robot",
        required_unless_present = "robot"
    )]
    pub urdf: Option<PathBuf>,
    /// A robot shipped with the project (paper-2link, panda, ur5), from any directory.
    #[arg(long, value_name = "NAME")]
    pub robot: Option<String>,
    /// The chain's tip link (default: a shipped robot's own; for a file, the leaf with the
    /// most movable joints from the root).
    #[arg(long, value_name = "LINK")]
    pub tip: Option<String>,
    /// Gravity in the root frame, m/s² (default 0,0,-9.81).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_gravity, allow_hyphen_values = true)]
    pub gravity: Option<[f64; 3]>,
}

impl ModelArgs {
    pub fn load(&self) -> anyhow::Result<Robot> {
        let opts = Options {
            tip: self.tip.clone(),
            gravity: self.gravity.unwrap_or(robot::DEFAULT_GRAVITY),
        };
        let r = match (&self.urdf, &self.robot) {
            (Some(path), _) => Robot::from_urdf_file(path, &opts)?,
            (None, Some(name)) => Robot::shipped(name, &opts)?,
            (None, None) => bail!("give --urdf FILE or --robot NAME"),
        };
        Ok(r)
    }

    /// These options as a child's command line (a URDF path made absolute, since a child may
    /// run elsewhere).
    pub fn to_args(&self) -> anyhow::Result<Vec<String>> {
        let mut a = Vec::new();
        if let Some(p) = &self.urdf {
            a.push("--urdf".into());
            a.push(std::path::absolute(p)?.display().to_string());
        }
        if let Some(r) = &self.robot {
            a.extend(["--robot".into(), r.clone()]);
        }
        if let Some(t) = &self.tip {
            a.extend(["--tip".into(), t.clone()]);
        }
        if let Some(g) = self.gravity {
            a.push(format!("--gravity={:?},{:?},{:?}", g[0], g[1], g[2]));
        }
        Ok(a)
    }
}

fn parse_gravity(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("'{s}' is not X,Y,Z: {e}"))?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|g| g.is_finite()) => Ok([*x, *y, *z]),
        _ => Err(format!("'{s}' is not three finite numbers X,Y,Z")),
    }
}

/// A comma-separated list of finite numbers, one per joint, as `{:?}` writes them (exact).
pub fn parse_list(s: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|x| {
            let x = x.trim();
            x.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("'{x}' is not a finite number"))
        })
        .collect()
}

/// The inverse of [`parse_list`], bit for bit.
pub fn list_arg(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:?}"))
        .collect::<Vec<_>>()
        .join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gravity_option_parses_three_finite_numbers() {
        assert_eq!(parse_gravity("0,0,-9.81").unwrap(), [0.0, 0.0, -9.81]);
        assert!(parse_gravity("0,0").unwrap_err().contains("three"));
        assert!(parse_gravity("0,0,inf").is_err());
        assert!(parse_gravity("a,b,c").unwrap_err().contains("'a,b,c'"));
    }

    #[test]
    fn a_list_round_trips_exactly() {
        let v = [0.1, -1.0 / 3.0, 2.5e-300, 0.0];
        assert_eq!(parse_list(&list_arg(&v)).unwrap(), v);
        assert_eq!(parse_list("1,x").unwrap_err(), "'x' is not a finite number");
        assert_eq!(
            parse_list("1,inf").unwrap_err(),
            "'inf' is not a finite number"
        );
    }
}
