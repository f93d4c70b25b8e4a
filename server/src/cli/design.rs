//! `cartpole-lab design`: the augmented state feedback of seed section IV for a
//! configuration, by pole placement or LQR, as a table or as JSON.
//!
//! ```text
//! cartpole-lab design --config gantry --place=-6,-13,-14,-2+1.6i,-2-1.6i --json
//! cartpole-lab design --config inverted --lqr-q 200,0,500,0,1300 --lqr-r 0.35 --json
//! ```

use anyhow::{anyhow, bail, Context};
use rt_loop::design::{design, design_discrete, Design, DesignError, DesignSpec};
use rt_loop::{Configuration, RigParams};
use std::path::PathBuf;

type Complex = rt_loop::design::Complex64;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Configuration: gantry, inverted or swing_up (the swing-up's catch is the
    /// upright design).
    #[arg(long)]
    pub config: String,
    /// Pole placement: the 5 closed-loop poles, comma-separated, complex ones as
    /// `a+bi` in conjugate pairs, e.g. `--place=-6,-13,-14,-2+1.6i,-2-1.6i`.
    #[arg(long, allow_hyphen_values = true, conflicts_with_all = ["lqr_q", "lqr_r"])]
    pub place: Option<String>,
    /// LQR state weight Q: 5 diagonal entries or 25 entries row by row.
    #[arg(long, allow_hyphen_values = true)]
    pub lqr_q: Option<String>,
    /// LQR input weight R (> 0).
    #[arg(long, allow_hyphen_values = true)]
    pub lqr_r: Option<String>,
    /// With LQR: the discrete regulator at the rig's sample rate (ZOH + DARE).
    #[arg(long)]
    pub discrete: bool,
    /// Rig parameter file (TOML or JSON); the paper's Tables I-III otherwise.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    print!("{}", render(&args)?);
    Ok(())
}

/// The output `run` prints: JSON or the table.
fn render(args: &Args) -> anyhow::Result<String> {
    let configuration: Configuration = args
        .config
        .parse()
        .map_err(|e: rt_loop::configuration::UnknownConfiguration| anyhow!("--config: {e}"))?;
    let params = match &args.rig {
        Some(path) => RigParams::load(path).with_context(|| format!("--rig {}", path.display()))?,
        None => RigParams::default(),
    };
    let spec = spec_from_args(args)?;
    let result = match (&spec, args.discrete) {
        (DesignSpec::Lqr { q, r }, true) => design_discrete(&params, configuration, q, *r),
        (DesignSpec::Poles(_), true) => {
            bail!("--discrete: only for an LQR design (--lqr-q, --lqr-r)")
        }
        _ => design(&params, configuration, &spec),
    };
    let d = result.map_err(|e| anyhow!(name_argument(&e)))?;
    Ok(if args.json {
        serde_json::to_string_pretty(&d)? + "\n"
    } else {
        table(&d)
    })
}

fn spec_from_args(args: &Args) -> anyhow::Result<DesignSpec> {
    match (&args.place, &args.lqr_q, &args.lqr_r) {
        (Some(p), None, None) => {
            let poles = parse_list(p, "--place", parse_complex)?;
            Ok(DesignSpec::Poles(poles))
        }
        (None, Some(q), Some(r)) => {
            let q = parse_list(q, "--lqr-q", parse_real)?;
            let r = parse_real(r.trim()).map_err(|e| anyhow!("--lqr-r: {e}"))?;
            DesignSpec::lqr_from_entries(&q, r).map_err(|e| anyhow!(name_argument(&e)))
        }
        (None, Some(_), None) => bail!("--lqr-r: missing; an LQR design needs the input weight R"),
        (None, None, Some(_)) => bail!("--lqr-q: missing; an LQR design needs the state weight Q"),
        _ => bail!("give either --place=POLES or --lqr-q Q --lqr-r R"),
    }
}

/// The library names fields (`poles[3]`, `q`, `r`); say which argument they came from.
fn name_argument(e: &DesignError) -> String {
    let f = e.field.as_str();
    let arg = if let Some(i) = f.strip_prefix("poles[").and_then(|s| s.strip_suffix(']')) {
        match i.parse::<usize>() {
            Ok(i) => format!("--place (pole {})", i + 1),
            Err(_) => "--place".to_string(),
        }
    } else if f == "poles" {
        "--place".to_string()
    } else if f == "q" || f.starts_with("q[") {
        "--lqr-q".to_string()
    } else if f == "r" || f.starts_with("r[") {
        "--lqr-r".to_string()
    } else if let Some(p) = f.strip_prefix("params.") {
        format!("rig parameter `{p}`")
    } else if f == "configuration" {
        "--config".to_string()
    } else {
        f.to_string()
    };
    format!("{arg}: {}", e.reason)
}

/// Why a number on the command line is refused (after the entry's name).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
enum NumberError {
    #[error("is not a number")]
    NotANumber,
    #[error("must be finite")]
    NotFinite,
    #[error("is empty")]
    Empty,
    #[error("real part {0}")]
    Real(Box<NumberError>),
    #[error("imaginary part {0}")]
    Imaginary(Box<NumberError>),
}

fn parse_list<T>(
    s: &str,
    arg: &str,
    item: impl Fn(&str) -> Result<T, NumberError>,
) -> anyhow::Result<Vec<T>> {
    s.split(',')
        .enumerate()
        .map(|(i, v)| {
            item(v.trim()).map_err(|e| anyhow!("{arg}: entry {} `{}`: {e}", i + 1, v.trim()))
        })
        .collect()
}

fn parse_real(s: &str) -> Result<f64, NumberError> {
    let v: f64 = s.parse().map_err(|_| NumberError::NotANumber)?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(NumberError::NotFinite)
    }
}

/// `-6`, `-2+1.6i`, `-2-1.6i`, `1.6i`, `-i` (also with `j`).
fn parse_complex(s: &str) -> Result<Complex, NumberError> {
    let s: String = s.chars().filter(|c| !c.is_whitespace()).collect();
    if s.is_empty() {
        return Err(NumberError::Empty);
    }
    let Some(body) = s.strip_suffix('i').or_else(|| s.strip_suffix('j')) else {
        return parse_real(&s).map(|re| Complex::new(re, 0.0));
    };
    // The sign that starts the imaginary part: the last + or - not at the start
    // and not an exponent's.
    let bytes = body.as_bytes();
    let split = (1..bytes.len())
        .rev()
        .find(|&i| (bytes[i] == b'+' || bytes[i] == b'-') && !matches!(bytes[i - 1], b'e' | b'E'));
    let (re, im) = match split {
        Some(i) => (&body[..i], &body[i..]),
        None => ("0", body),
    };
    let im = match im {
        "" | "+" => "1",
        "-" => "-1",
        x => x,
    };
    let re = parse_real(re).map_err(|e| NumberError::Real(Box::new(e)))?;
    let im = parse_real(im).map_err(|e| NumberError::Imaginary(Box::new(e)))?;
    Ok(Complex::new(re, im))
}

fn fmt_complex(c: &Complex) -> String {
    if c.im == 0.0 {
        format!("{:.4}", c.re)
    } else {
        format!(
            "{:.4} {} {:.4}i",
            c.re,
            if c.im < 0.0 { '-' } else { '+' },
            c.im.abs()
        )
    }
}

fn table(d: &Design) -> String {
    let mut s = String::new();
    let row = |v: &[f64]| v.iter().map(|x| format!("{x:>11.4}")).collect::<String>();
    s += &format!("configuration   {}\n", d.configuration.name());
    s += &format!("method          {}\n", d.method);
    s += &format!("K               [{}]\n", row(&d.k));
    s += &format!(
        "rank (eq. 17)   {} (singular values {})\n",
        d.rank,
        d.controllability_singular_values
            .iter()
            .map(|v| format!("{v:.3e}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    if let Some(r) = d.residual {
        s += &format!("residual        {r:.3e}\n");
    }
    s += "eigenvalues\n";
    for e in &d.eigenvalues {
        s += &format!("                {}\n", fmt_complex(e));
    }
    s += "A1 (eq. 15)\n";
    for r in &d.a {
        s += &format!("                {}\n", row(r));
    }
    s += &format!("B1              {}\n", row(&d.b));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    fn render_cmd(line: &str) -> anyhow::Result<String> {
        let argv = std::iter::once("design").chain(line.split_whitespace());
        render(&Cli::try_parse_from(argv)?.args)
    }

    #[test]
    fn the_contract_commands_print_the_contract_json() {
        let out = render_cmd("--config gantry --place=-6,-13,-14,-2+1.6i,-2-1.6i --json").unwrap();
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["rank"], 5);
        let k: Vec<f64> = v["K"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert!(
            (k[0] - 135.10).abs() < 0.01 && (k[4] + 146.36).abs() < 0.01,
            "{k:?}"
        );
        assert!(v["eigenvalues"][3]["im"].as_f64().unwrap().abs() > 1.5);
        let out =
            render_cmd("--config inverted --lqr-q 200,0,500,0,1300 --lqr-r 0.35 --json").unwrap();
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["rank"], 5);
        assert!(
            (v["K"][2].as_f64().unwrap() - 95.88).abs() < 0.01,
            "{}",
            v["K"]
        );
        assert!(v["residual"].as_f64().unwrap() < 1e-10);
        // Without --json: a table.
        let table = render_cmd("--config inverted --lqr-q 200,0,500,0,1300 --lqr-r 0.35").unwrap();
        assert!(
            table.contains("rank (eq. 17)   5") && table.contains("-11.68"),
            "{table}"
        );
    }

    #[test]
    fn bad_input_names_the_argument() {
        let err = |line: &str| render_cmd(line).unwrap_err().to_string();
        let e = err("--config gantry --place=-6,-13,-14,-2+1.6x,-2-1.6i");
        assert!(e.starts_with("--place: entry 4"), "{e}");
        let e = err("--config gantry --place=-6,-13,-14,-2+1.6i");
        assert!(
            e.starts_with("--place:") && e.contains("give 5 poles, got 4"),
            "{e}"
        );
        let e = err("--config gantry --place=-6,-13,-14,-2+1.6i,-2-1.5i");
        assert!(
            e.starts_with("--place (pole 4)") && e.contains("conjugate"),
            "{e}"
        );
        let e = err("--config inverted --lqr-q 200,0,-500,0,1300 --lqr-r 0.35");
        assert!(e.starts_with("--lqr-q:") && e.contains("indefinite"), "{e}");
        let e = err("--config inverted --lqr-q 200,0,500,0,1300 --lqr-r -1");
        assert!(e.starts_with("--lqr-r:"), "{e}");
        let e = err("--config upside --lqr-q 1,1,1,1,1 --lqr-r 1");
        assert!(e.starts_with("--config:"), "{e}");
        let e = err("--config inverted --lqr-q 1,1,1,1,1");
        assert!(e.starts_with("--lqr-r: missing"), "{e}");
    }

    #[test]
    fn complex_forms() {
        assert_eq!(parse_complex("-6").unwrap(), Complex::new(-6.0, 0.0));
        assert_eq!(parse_complex("-2+1.6i").unwrap(), Complex::new(-2.0, 1.6));
        assert_eq!(parse_complex("-2-1.6i").unwrap(), Complex::new(-2.0, -1.6));
        assert_eq!(parse_complex("1.5i").unwrap(), Complex::new(0.0, 1.5));
        assert_eq!(
            parse_complex("-1e-3-2e+1j").unwrap(),
            Complex::new(-1e-3, -20.0)
        );
        assert_eq!(parse_complex("-3-i").unwrap(), Complex::new(-3.0, -1.0));
        assert!(parse_complex("-2+1.6x").is_err());
        assert!(parse_complex("").is_err());
        assert!(parse_complex("nan").is_err());
    }
}
