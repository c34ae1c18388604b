//! The linearized tracking-error dynamics under each FTC rule (`ftc::error_dynamics`): the
//! least stable eigenvalue at representative poses, for both gain sets, the ideal and the
//! realistic arm, a fault on either joint, α in {0, 0.2, 0.5, 0.7}; then the α at which each
//! rule loses linear stability. docs/FTC.md quotes it.
//! `cargo run --release -p ftc --example error_eigenvalues [-- --poses]`

use arm::ArmParams;
use controller::Gains;
use ftc::error_dynamics::{
    alpha_limit, linearize, loop_gain, FaultCase, LinearizeError, Pose, Remedy, Spectrum,
    TruePlant, View,
};
use ipc_types::DT;

const ALPHAS: [f64; 4] = [0.0, 0.2, 0.5, 0.7];

fn gain_sets() -> [(&'static str, Gains); 2] {
    [
        ("damped", Gains::damped()),
        ("paper-literal", Gains::paper_literal()),
    ]
}

fn plants(nominal: &ArmParams) -> [(&'static str, TruePlant); 2] {
    [
        ("ideal", TruePlant::ideal(nominal)),
        ("realistic", TruePlant::realistic(nominal)),
    ]
}

fn spectrum(
    nominal: &ArmParams,
    plant: &TruePlant,
    gains: &Gains,
    fault: FaultCase,
    pose: &Pose,
) -> Result<Spectrum, LinearizeError> {
    Ok(Spectrum::of(&linearize(
        nominal, plant, gains, &fault, pose, DT,
    )?))
}

fn cell(s: &Spectrum) -> String {
    let l = s.least_stable();
    format!(
        "{:+.3}{:+.2}j / {:.4}",
        l.re,
        l.im.abs(),
        s.spectral_radius()
    )
}

fn main() -> Result<(), LinearizeError> {
    let per_pose = std::env::args().any(|a| a == "--poses");
    let nominal = ArmParams::default();
    let poses = Pose::representative();
    println!(
        "Least stable eigenvalue of the continuous error system / spectral radius of the sampled \
         one (100 Hz, torque held over the tick); worst over the {} poses{}.\n",
        poses.len(),
        if per_pose { ", then per pose" } else { "" }
    );
    for (gname, gains) in gain_sets() {
        for (pname, plant) in plants(&nominal) {
            println!("{gname} gains, {pname} arm:\n");
            println!("| faulty joint | alpha | none | gs (eq. 5) | comp |");
            println!("|---|---|---|---|---|");
            for joint in 0..2 {
                for alpha in ALPHAS {
                    let mut row = format!("| {} | {alpha} |", joint + 1);
                    for remedy in Remedy::ALL {
                        let fault = FaultCase {
                            joint,
                            alpha,
                            remedy,
                        };
                        // Worst pose: the largest real part; the largest radius separately.
                        let mut worst: Option<Spectrum> = None;
                        let mut radius = 0.0f64;
                        for p in &poses {
                            let s = spectrum(&nominal, &plant, &gains, fault, p)?;
                            radius = radius.max(s.spectral_radius());
                            if worst.is_none_or(|w| s.least_stable().re > w.least_stable().re) {
                                worst = Some(s);
                            }
                        }
                        let l = worst.map(|w| w.least_stable()).unwrap_or_default();
                        row.push_str(&format!(" {:+.3}{:+.2}j / {radius:.4} |", l.re, l.im.abs()));
                    }
                    println!("{row}");
                }
            }
            println!();
        }
    }
    println!("The smallest alpha (grid 0.005) at which a rule loses stability at some pose:\n");
    println!("| gains | arm | faulty joint | view | none | gs (eq. 5) | comp |");
    println!("|---|---|---|---|---|---|---|");
    for (gname, gains) in gain_sets() {
        for (pname, plant) in plants(&nominal) {
            for joint in 0..2 {
                for (vname, view) in [("continuous", View::Continuous), ("sampled", View::Sampled)]
                {
                    let mut row = format!("| {gname} | {pname} | {} | {vname} |", joint + 1);
                    for remedy in Remedy::ALL {
                        let a = alpha_limit(
                            &nominal, &plant, &gains, joint, remedy, &poses, DT, view, 0.005, 0.99,
                        )?;
                        row.push_str(&match a {
                            Some(a) => format!(" {a:.3} |"),
                            None => " stable to 0.99 |".into(),
                        });
                    }
                    println!("{row}");
                }
            }
        }
    }
    println!("\nThe same per pose (sampled view):\n");
    println!("| gains | arm | pose | faulty joint | none | gs (eq. 5) | comp |");
    println!("|---|---|---|---|---|---|---|");
    for (gname, gains) in gain_sets() {
        for (pname, plant) in plants(&nominal) {
            for p in &poses {
                for joint in 0..2 {
                    let mut row = format!("| {gname} | {pname} | {} | {} |", p.name, joint + 1);
                    for remedy in Remedy::ALL {
                        let a = alpha_limit(
                            &nominal,
                            &plant,
                            &gains,
                            joint,
                            remedy,
                            std::slice::from_ref(p),
                            DT,
                            View::Sampled,
                            0.005,
                            0.99,
                        )?;
                        row.push_str(&match a {
                            Some(a) => format!(" {a:.3} |"),
                            None => " stable to 0.99 |".into(),
                        });
                    }
                    println!("{row}");
                }
            }
        }
    }
    println!(
        "\nLoop-gain eigenvalues mu (M_t^-1 Lambda C M^ D; the same for both gain sets) at \
         alpha = 0.7:\n"
    );
    println!("| arm | pose | faulty joint | none | gs (eq. 5) | comp |");
    println!("|---|---|---|---|---|---|");
    for (pname, plant) in plants(&nominal) {
        for p in &poses {
            for joint in 0..2 {
                let mut row = format!("| {pname} | {} | {} |", p.name, joint + 1);
                for remedy in Remedy::ALL {
                    let fault = FaultCase {
                        joint,
                        alpha: 0.7,
                        remedy,
                    };
                    let mu = loop_gain(&nominal, &plant, &Gains::damped(), &fault, p)?;
                    row.push_str(&format!(
                        " {:.3}{:+.3}j, {:.3}{:+.3}j |",
                        mu[0].re, mu[0].im, mu[1].re, mu[1].im
                    ));
                }
                println!("{row}");
            }
        }
    }
    if per_pose {
        for (gname, gains) in gain_sets() {
            for (pname, plant) in plants(&nominal) {
                println!("\n{gname} gains, {pname} arm, per pose:\n");
                println!("| pose | faulty joint | alpha | none | gs (eq. 5) | comp |");
                println!("|---|---|---|---|---|---|");
                for p in &poses {
                    for joint in 0..2 {
                        for alpha in ALPHAS {
                            let mut row = format!("| {} | {} | {alpha} |", p.name, joint + 1);
                            for remedy in Remedy::ALL {
                                let fault = FaultCase {
                                    joint,
                                    alpha,
                                    remedy,
                                };
                                let s = spectrum(&nominal, &plant, &gains, fault, p)?;
                                row.push_str(&format!(" {} |", cell(&s)));
                            }
                            println!("{row}");
                        }
                    }
                }
            }
        }
    }
    Ok(())
}
