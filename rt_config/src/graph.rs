//! The dataflow the system configuration declares: each process lists the topics it publishes
//! (`outputs`) and the topics it reads (`inputs`, with queue and deadline), the way a dora
//! `dataflow.yml` does. Loading checks the graph whole: every input of an enabled process has a
//! producer, no topic has two, every name is a topic. `cinepilot graph` prints it, the launcher
//! and the systemd units are made from it, and each process opens exactly the ports it declares.

use crate::schema::{Common, Input, SystemConfig};
use shared_types::topics::{by_name, ALL_TOPICS};
use std::fmt::Write as _;

/// One process of the graph.
#[derive(Debug, Clone, Copy)]
pub struct Node<'a> {
    pub name: &'static str,
    pub common: Common<'a>,
}

/// The declared dataflow of one configuration.
#[derive(Debug, Clone)]
pub struct Graph<'a> {
    /// Every process section, enabled or not, in schema order.
    pub nodes: Vec<Node<'a>>,
    /// Topics published from outside the process set.
    pub external: &'a [String],
}

/// A graph that cannot run: the key it is about (`planner.inputs.shot`, `sim.outputs`), the
/// topic, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphError {
    pub key: String,
    pub topic: String,
    pub message: String,
}

/// Who publishes a topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Producer {
    Process(&'static str),
    /// `[external] outputs`.
    External,
    /// Published by every process's loop (`stats`).
    EveryProcess,
}

impl std::fmt::Display for Producer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Producer::Process(p) => f.write_str(p),
            Producer::External => f.write_str("[external]"),
            Producer::EveryProcess => f.write_str("every process"),
        }
    }
}

impl<'a> Graph<'a> {
    pub fn of(cfg: &'a SystemConfig) -> Self {
        Self {
            nodes: cfg
                .processes()
                .into_iter()
                .map(|(name, common)| Node { name, common })
                .collect(),
            external: &cfg.external.outputs,
        }
    }

    /// The processes that run.
    pub fn enabled(&self) -> impl Iterator<Item = &Node<'a>> {
        self.nodes.iter().filter(|n| n.common.enabled)
    }

    /// Who publishes `topic` among the enabled processes and `[external]`.
    pub fn producers(&self, topic: &str) -> Vec<Producer> {
        if by_name(topic).is_some_and(|t| t.implicit) {
            return vec![Producer::EveryProcess];
        }
        let mut out: Vec<Producer> = self
            .enabled()
            .filter(|n| n.common.outputs.iter().any(|o| o == topic))
            .map(|n| Producer::Process(n.name))
            .collect();
        if self.external.iter().any(|o| o == topic) {
            out.push(Producer::External);
        }
        out
    }

    /// The enabled processes that read `topic`, with their input settings.
    pub fn consumers(&self, topic: &str) -> Vec<(&'static str, &'a Input)> {
        self.enabled()
            .filter_map(|n| n.common.inputs.get(topic).map(|i| (n.name, i)))
            .collect()
    }

    /// Checks that the graph can run: names are topics, no topic has two producers, and every
    /// input of an enabled process has one.
    pub fn check(&self) -> Result<(), GraphError> {
        let bad = |key: String, topic: &str, message: String| GraphError {
            key,
            topic: topic.to_string(),
            message,
        };
        let known = || {
            ALL_TOPICS
                .iter()
                .map(|t| t.name)
                .collect::<Vec<_>>()
                .join(", ")
        };
        let declared = self
            .nodes
            .iter()
            .map(|n| {
                (
                    format!("{}.outputs", n.name),
                    n.common.outputs,
                    n.common.enabled,
                )
            })
            .chain(std::iter::once((
                "external.outputs".to_string(),
                self.external,
                true,
            )));
        for (key, outputs, _) in declared.clone() {
            for (i, topic) in outputs.iter().enumerate() {
                match by_name(topic) {
                    None => {
                        return Err(bad(
                            key,
                            topic,
                            format!("unknown topic; known: {}", known()),
                        ))
                    }
                    Some(t) if t.implicit => {
                        return Err(bad(
                            key,
                            topic,
                            "every process publishes it by itself; do not declare it".into(),
                        ))
                    }
                    Some(_) if outputs[..i].contains(topic) => {
                        return Err(bad(key, topic, "listed twice".into()))
                    }
                    Some(_) => {}
                }
            }
        }
        for (key, outputs, enabled) in declared {
            if !enabled {
                continue;
            }
            for topic in outputs {
                let producers = self.producers(topic);
                if producers.len() > 1 {
                    let who: Vec<String> = producers.iter().map(|p| p.to_string()).collect();
                    return Err(bad(
                        key,
                        topic,
                        format!(
                            "'{topic}' has more than one producer ({}); a topic has one",
                            who.join(", ")
                        ),
                    ));
                }
            }
        }
        for node in self.enabled() {
            for topic in node.common.inputs.keys() {
                if self.producers(topic).is_empty() {
                    return Err(bad(
                        format!("{}.inputs.{topic}", node.name),
                        topic,
                        format!(
                            "no enabled process publishes '{topic}': add it to a process's \
                             `outputs`, enable its producer, or list it under [external] outputs"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Topics with no reader among the enabled processes (published into the void: worth a
    /// look, not an error; tools such as `cinepilot echo` may read them).
    pub fn unread_outputs(&self) -> Vec<(&'static str, &'a str)> {
        self.enabled()
            .flat_map(|n| n.common.outputs.iter().map(move |o| (n.name, o.as_str())))
            .filter(|(_, t)| self.consumers(t).is_empty())
            .collect()
    }

    /// The graph as a table a person reads in a minute: per process its rate, its outputs and
    /// its inputs with queue and deadline; then per topic who publishes it and who reads it.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:<11} {:>8} {:>10}  {:<28} inputs (queue, deadline)",
            "process", "rate", "deadline", "outputs"
        );
        for n in self.enabled() {
            let c = &n.common;
            let rate = c.rate_hz.map_or("event".into(), |r| format!("{r} Hz"));
            let deadline = c
                .cycle_deadline_ms
                .map_or("-".into(), |d| format!("{d} ms"));
            let inputs: Vec<String> = c
                .inputs
                .iter()
                .map(|(t, i)| format!("{t} ({}, {})", i.queue, deadline_text(i)))
                .collect();
            let _ = writeln!(
                s,
                "{:<11} {:>8} {:>10}  {:<28} {}",
                n.name,
                rate,
                deadline,
                c.outputs.join(", "),
                inputs.join(", ")
            );
        }
        let disabled: Vec<&str> = self
            .nodes
            .iter()
            .filter(|n| !n.common.enabled)
            .map(|n| n.name)
            .collect();
        if !disabled.is_empty() {
            let _ = writeln!(s, "not running: {}", disabled.join(", "));
        }
        let _ = writeln!(s, "\n{:<15} {:<22} readers", "topic", "publisher");
        for t in ALL_TOPICS {
            let producers: Vec<String> = self
                .producers(t.name)
                .iter()
                .map(|p| p.to_string())
                .collect();
            let readers: Vec<&str> = self.consumers(t.name).iter().map(|(p, _)| *p).collect();
            if producers.is_empty() && readers.is_empty() || t.implicit {
                continue;
            }
            let publisher = if producers.is_empty() {
                "NONE".to_string()
            } else {
                producers.join(", ")
            };
            let _ = writeln!(s, "{:<15} {:<22} {}", t.name, publisher, readers.join(", "));
        }
        s
    }

    /// The graph in Graphviz: processes as boxes, topics as edges labelled with queue and
    /// deadline.
    pub fn to_dot(&self) -> String {
        let mut s = String::from("digraph cinepilot {\n  rankdir=LR;\n  node [shape=box, fontname=\"DejaVu Sans\"];\n  edge [fontname=\"DejaVu Sans\", fontsize=10];\n");
        for n in self.enabled() {
            let rate = n
                .common
                .rate_hz
                .map_or("event".into(), |r| format!("{r} Hz"));
            let _ = writeln!(s, "  {} [label=\"{}\\n{}\"];", n.name, n.name, rate);
        }
        if !self.external.is_empty() {
            let _ = writeln!(s, "  external [shape=ellipse, style=dashed];");
        }
        for n in self.enabled() {
            for (topic, input) in n.common.inputs {
                for p in self.producers(topic) {
                    let from = match p {
                        Producer::Process(name) => name,
                        Producer::External => "external",
                        Producer::EveryProcess => continue,
                    };
                    let _ = writeln!(
                        s,
                        "  {from} -> {} [label=\"{topic}\\nq{} {}\"];",
                        n.name,
                        input.queue,
                        deadline_text(input)
                    );
                }
            }
        }
        s.push_str("}\n");
        s
    }
}

fn deadline_text(i: &Input) -> String {
    i.deadline_ms
        .map_or("no deadline".into(), |d| format!("{d} ms"))
}

#[cfg(test)]
mod tests {
    use crate::{load_str, ConfigError, SystemConfig};
    use std::path::Path;

    const FLOW: &str = r#"[system]
domain = "graph_test"

[planner]
rate_hz = 5.0
outputs = ["trajectory"]
inputs.actor_forecast = { deadline_ms = 1000 }
inputs.shot = {}

[forecaster]
outputs = ["actor_forecast"]

[director]
outputs = ["shot"]
"#;

    fn parse(text: &str) -> Result<SystemConfig, ConfigError> {
        load_str(text, Path::new("flow.toml"))
    }

    #[test]
    fn a_declared_flow_loads_and_names_producers_and_readers() {
        let cfg = parse(FLOW).unwrap();
        let g = cfg.graph();
        assert_eq!(
            g.producers("shot"),
            vec![super::Producer::Process("director")]
        );
        assert_eq!(g.consumers("actor_forecast")[0].0, "planner");
        assert_eq!(cfg.planner.inputs["shot"].deadline_ms, None);
        assert_eq!(g.unread_outputs(), vec![("planner", "trajectory")]);
        let table = g.table();
        assert!(table.contains("shot (1, no deadline)"), "{table}");
        assert!(
            g.to_dot().contains("director -> planner [label=\"shot"),
            "{}",
            g.to_dot()
        );
    }

    #[test]
    fn planner_input_that_nobody_publishes_is_refused_naming_the_topic_and_the_line() {
        let e = parse(&FLOW.replace("[director]\noutputs = [\"shot\"]\n", "")).unwrap_err();
        assert_eq!(e.key.as_deref(), Some("planner.inputs.shot"), "{e}");
        assert_eq!(e.line, Some(8), "{e}");
        assert!(e.message.contains("'shot'"), "{e}");
        assert!(e.to_string().contains("flow.toml"), "{e}");
    }

    #[test]
    fn a_disabled_producer_does_not_feed_an_input() {
        let e =
            parse(&FLOW.replace("[forecaster]\n", "[forecaster]\nenabled = false\n")).unwrap_err();
        assert_eq!(
            e.key.as_deref(),
            Some("planner.inputs.actor_forecast"),
            "{e}"
        );
    }

    #[test]
    fn an_external_producer_feeds_an_input() {
        let text = FLOW.replace(
            "[director]\noutputs = [\"shot\"]\n",
            "[external]\noutputs = [\"shot\"]\n",
        );
        let cfg = parse(&text).unwrap();
        assert_eq!(
            cfg.graph().producers("shot"),
            vec![super::Producer::External]
        );
    }

    #[test]
    fn a_topic_published_twice_is_refused_naming_both_producers() {
        let e = parse(&FLOW.replace(
            "[director]\noutputs = [\"shot\"]",
            "[director]\noutputs = [\"shot\", \"trajectory\"]",
        ))
        .unwrap_err();
        assert_eq!(e.key.as_deref(), Some("director.outputs"), "{e}");
        assert!(
            e.message.contains("director") && e.message.contains("planner"),
            "{e}"
        );
        assert_eq!(e.line, Some(14), "{e}");
    }

    #[test]
    fn an_unknown_or_implicit_output_is_refused() {
        let e = parse(&FLOW.replace("outputs = [\"shot\"]", "outputs = [\"shots\"]")).unwrap_err();
        assert_eq!(e.key.as_deref(), Some("director.outputs"), "{e}");
        assert!(e.message.contains("unknown topic"), "{e}");
        assert_eq!(e.line, Some(14), "{e}");
        let e = parse(&FLOW.replace("outputs = [\"shot\"]", "outputs = [\"shot\", \"stats\"]"))
            .unwrap_err();
        assert!(e.message.contains("every process publishes it"), "{e}");
    }

    #[test]
    fn the_shipped_profiles_have_a_producer_for_every_input() {
        for (name, text) in [("sim", crate::SIM_PROFILE), ("drone", crate::DRONE_PROFILE)] {
            let cfg = load_str(text, Path::new(name)).unwrap_or_else(|e| panic!("{e}"));
            let g = cfg.graph();
            for n in g.enabled() {
                for topic in n.common.inputs.keys() {
                    assert!(!g.producers(topic).is_empty(), "{name}: {}.{topic}", n.name);
                }
            }
            assert!(
                !g.producers("shot").is_empty(),
                "{name}: the shot has a producer"
            );
        }
    }
}
