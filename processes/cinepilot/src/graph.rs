//! `cinepilot graph`: the dataflow a configuration declares, as a table or as Graphviz, and a
//! check that every input has a producer (the same check every program runs when it loads the
//! configuration, so `--check` is how a deployer asks before starting anything).

use harness::process::ProcessArgs;
use rt_config::{ConfigError, Layered, SystemConfig};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct GraphArgs {
    #[command(flatten)]
    pub args: ProcessArgs,
    /// Only check: exit 0 when every input of an enabled process has exactly one producer,
    /// 2 (naming the file, line, process and topic) when not.
    #[arg(long)]
    pub check: bool,
    /// Write the graph in Graphviz dot to this file (`-` for standard output).
    #[arg(long)]
    pub dot: Option<PathBuf>,
    /// Lay a variant over the configuration (repeatable, in order): a name from
    /// `rt_config/profiles/variants/` or a variant file (`F.toml`).
    #[arg(long = "variant", value_name = "NAME")]
    pub variant: Vec<String>,
}

/// The configuration of `--config` or `--profile`, with the variants laid over it.
fn load(a: &GraphArgs) -> Result<SystemConfig, ConfigError> {
    let mut layers = match &a.args.config {
        Some(path) => Layered::from_file(path)?,
        None => Layered::profile(&a.args.profile)?,
    };
    for v in &a.variant {
        layers.add_variant(v)?;
    }
    layers.config()
}

pub fn run(a: GraphArgs) -> Result<ExitCode, String> {
    let cfg = match load(&a) {
        Ok(cfg) => cfg,
        Err(e) => {
            eprintln!("cinepilot: {e}");
            return Ok(ExitCode::from(rt_config::EXIT_CONFIG as u8));
        }
    };
    let graph = cfg.graph();
    if let Some(path) = &a.dot {
        let dot = graph.to_dot();
        if path.as_os_str() == "-" {
            print!("{dot}");
        } else {
            std::fs::write(path, dot).map_err(|e| format!("{}: {e}", path.display()))?;
            eprintln!("wrote {}", path.display());
        }
    }
    let processes = graph.enabled().count();
    if a.check {
        println!(
            "{}{}: graph ok: {processes} processes, every input has a producer",
            cfg.source.display(),
            with_variants(&a.variant)
        );
    } else if a.dot.is_none() {
        println!("{}{}\n", cfg.source.display(), with_variants(&a.variant));
        print!("{}", graph.table());
        for (process, topic) in graph.unread_outputs() {
            println!("note: {process} publishes '{topic}', which no enabled process reads");
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// ` + online-map + fused` after the base file's name, when variants were laid over it.
fn with_variants(variants: &[String]) -> String {
    variants.iter().map(|v| format!(" + {v}")).collect()
}
