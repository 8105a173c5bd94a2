//! Layered configuration: a file may `include` others, later layers overlay earlier ones key by
//! key, and every value remembers the file and line it came from, so that an error in an
//! overlay names the overlay and not the base (format and rules: `rt_config/README.md`).
//!
//! A layer is an [`Overlay`]: read from a file (`include`, `remove`, `replace`, `[append.*]`
//! and ordinary keys) or built by a program from typed structs ([`Overlay::from_serialize`]).
//! [`Layered`] merges them in order and turns the result into a [`SystemConfig`].

use crate::load::ConfigError;
use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

/// Where a value was last set: the file (or the program's named origin) and the line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Origin {
    pub file: PathBuf,
    /// 1-based; `None` for a layer built by a program.
    pub line: Option<usize>,
}

/// The origin of every key of a merged configuration, by dotted path (`sim.outputs`,
/// `sim.outputs[1]` for a list element).
#[derive(Debug, Clone, Default)]
pub struct Origins(BTreeMap<String, Origin>);

impl Origins {
    /// The origin of `key`, or of its nearest enclosing key that has one.
    pub fn of(&self, key: &str) -> Option<&Origin> {
        let mut k = key;
        loop {
            if let Some(o) = self.0.get(k) {
                return Some(o);
            }
            k = &k[..k.rfind(['.', '['])?];
        }
    }

    fn drop_under(&mut self, key: &str) {
        let inner: Vec<String> = self
            .0
            .range(key.to_string()..)
            .map(|(k, _)| k)
            .take_while(|k| k.starts_with(key))
            .filter(|k| k.len() == key.len() || k[key.len()..].starts_with(['.', '[']))
            .cloned()
            .collect();
        for k in inner {
            self.0.remove(&k);
        }
    }
}

/// One layer: what a file or a program changes in the configuration below it.
#[derive(Debug, Clone)]
pub struct Overlay {
    /// Named in errors about the values this layer set.
    pub origin: PathBuf,
    /// Processes that must run below this layer (a variant that needs the simulator).
    pub requires: Vec<String>,
    /// Dotted paths deleted first (each must exist).
    pub remove: Vec<String>,
    /// Dotted paths whose value in `set` replaces the one below whole instead of merging.
    pub replace: Vec<String>,
    /// Values merged in: tables merge key by key, everything else replaces.
    pub set: toml::Table,
    /// Lists appended to the lists at the same paths (a value already there is not repeated).
    pub append: toml::Table,
    /// The line of each dotted path in `origin`'s text (`append.sim.outputs`, `remove[0]`).
    lines: BTreeMap<String, usize>,
}

impl Overlay {
    /// An empty layer a program fills in; `origin` is what errors will name (a scenario file).
    pub fn new(origin: impl Into<PathBuf>) -> Self {
        Self {
            origin: origin.into(),
            requires: Vec::new(),
            remove: Vec::new(),
            replace: Vec::new(),
            set: toml::Table::new(),
            append: toml::Table::new(),
            lines: BTreeMap::new(),
        }
    }

    /// A layer whose `set` is `value` serialised (a typed struct mirroring the schema).
    pub fn from_serialize<T: serde::Serialize>(
        origin: impl Into<PathBuf>,
        value: &T,
    ) -> Result<Self, ConfigError> {
        let mut o = Self::new(origin);
        o.set = toml::Table::try_from(value).map_err(|e| o.error(None, e.to_string()))?;
        Ok(o)
    }

    /// Parses an overlay file's text; returns it and its `include` list with each entry's line.
    pub fn parse(text: &str, origin: &Path) -> Result<(Self, Vec<(String, usize)>), ConfigError> {
        let mut o = Self::new(origin);
        let mut table: toml::Table = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| line_of(text, s.start));
            o.error_at(None, line, e.message().to_string())
        })?;
        if let Ok(doc) = toml::de::DeTable::parse(text) {
            spans(text, doc.get_ref(), "", &mut o.lines);
        }
        let strings = |o: &Self, key: &str, v: toml::Value| -> Result<Vec<String>, ConfigError> {
            let bad = || o.error(Some(key), "must be a list of strings".into());
            let list = v.as_array().ok_or_else(bad)?;
            list.iter()
                .map(|s| s.as_str().map(str::to_string).ok_or_else(bad))
                .collect()
        };
        let include = match table.remove("include") {
            Some(v) => strings(&o, "include", v)?
                .into_iter()
                .enumerate()
                .map(|(i, p)| (p, o.line(&format!("include[{i}]")).unwrap_or(1)))
                .collect(),
            None => Vec::new(),
        };
        if let Some(v) = table.remove("requires") {
            o.requires = strings(&o, "requires", v)?;
        }
        if let Some(v) = table.remove("remove") {
            o.remove = strings(&o, "remove", v)?;
        }
        if let Some(v) = table.remove("replace") {
            o.replace = strings(&o, "replace", v)?;
        }
        if let Some(v) = table.remove("append") {
            o.append = match v {
                toml::Value::Table(t) => t,
                _ => return Err(o.error(Some("append"), "must be a table".into())),
            };
        }
        o.set = table;
        Ok((o, include))
    }

    fn line(&self, key: &str) -> Option<usize> {
        let mut k = key;
        loop {
            if let Some(l) = self.lines.get(k) {
                return Some(*l);
            }
            k = &k[..k.rfind(['.', '['])?];
        }
    }

    fn origin_of(&self, file_key: &str) -> Origin {
        Origin {
            file: self.origin.clone(),
            line: self.line(file_key),
        }
    }

    fn error(&self, file_key: Option<&str>, message: String) -> ConfigError {
        self.error_at(file_key, file_key.and_then(|k| self.line(k)), message)
    }

    fn error_at(&self, key: Option<&str>, line: Option<usize>, message: String) -> ConfigError {
        ConfigError {
            file: self.origin.clone(),
            key: key.map(str::to_string),
            line,
            message,
        }
    }
}

/// Records the line of every key (and list element) of a parsed document under its path.
fn spans(text: &str, table: &toml::de::DeTable, prefix: &str, out: &mut BTreeMap<String, usize>) {
    for (k, v) in table {
        let path = join(prefix, k.get_ref());
        out.insert(path.clone(), line_of(text, k.span().start));
        value_spans(text, v, &path, out);
    }
}

fn value_spans(
    text: &str,
    v: &toml::Spanned<toml::de::DeValue>,
    path: &str,
    out: &mut BTreeMap<String, usize>,
) {
    match v.get_ref() {
        toml::de::DeValue::Table(t) => spans(text, t, path, out),
        toml::de::DeValue::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                let p = format!("{path}[{i}]");
                out.insert(p.clone(), line_of(text, item.span().start));
                value_spans(text, item, &p, out);
            }
        }
        _ => {}
    }
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

pub(crate) fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// The files shipped inside the binary, by their path in the repository.
fn embedded(path: &Path) -> Option<&'static str> {
    crate::EMBEDDED
        .iter()
        .find(|(name, _)| Path::new(name) == path)
        .map(|(_, text)| *text)
}

/// `path` with `.` and `..` taken out without asking the file system (embedded names).
fn normalise(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                if !out.pop() {
                    out.push("..");
                }
            }
            other => out.push(other),
        }
    }
    out
}

/// Where a layer's files are read from: the disk, or the files embedded in the binary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Store {
    Disk,
    Embedded,
}

impl Store {
    /// The one name of `path` in this store (a cycle shows as a name seen twice).
    fn resolve(self, path: &Path) -> PathBuf {
        match self {
            Store::Disk => std::fs::canonicalize(path).unwrap_or_else(|_| normalise(path)),
            Store::Embedded => normalise(path),
        }
    }

    fn read(self, path: &Path) -> Result<String, String> {
        match self {
            Store::Disk => std::fs::read_to_string(path).map_err(|e| e.to_string()),
            Store::Embedded => embedded(path)
                .map(str::to_string)
                .ok_or_else(|| "no such embedded file".to_string()),
        }
    }
}

/// A configuration merged from layers, with the origin of every value.
#[derive(Debug, Clone, Default)]
pub struct Layered {
    table: toml::Table,
    origins: Origins,
    /// The first layer's file: relative paths in the configuration start from its directory.
    source: PathBuf,
}

impl Layered {
    /// The file at `path` with everything it includes.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let mut l = Self {
            source: path.to_path_buf(),
            ..Self::default()
        };
        l.add_file(path)?;
        Ok(l)
    }

    /// Configuration text; `origin` names it in errors. Its includes are read from beside
    /// `origin` when that is a file on disk, else from the embedded profiles directory.
    pub fn from_text(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        let mut l = Self {
            source: origin.to_path_buf(),
            ..Self::default()
        };
        let (store, dir) = if origin.is_file() {
            (Store::Disk, origin.parent().unwrap_or(Path::new(".")))
        } else if embedded(origin).is_some() {
            (Store::Embedded, origin.parent().unwrap_or(Path::new("")))
        } else {
            (Store::Embedded, Path::new(crate::PROFILES_DIR))
        };
        l.add_text(text, origin, store, dir, &mut Vec::new())?;
        Ok(l)
    }

    /// An embedded profile (`sim`, `drone`) with its embedded includes.
    pub fn profile(name: &str) -> Result<Self, ConfigError> {
        let path = Path::new(crate::PROFILES_DIR).join(format!("{name}.toml"));
        let text = embedded(&path).ok_or_else(|| ConfigError {
            file: PathBuf::from(format!("<embedded profile '{name}'>")),
            key: None,
            line: None,
            message: format!(
                "no such profile; known: {}",
                crate::PROFILE_NAMES.join(", ")
            ),
        })?;
        Self::from_text(text, &path)
    }

    /// Overlays the file at `path` (and what it includes) on this configuration.
    pub fn add_file(&mut self, path: &Path) -> Result<(), ConfigError> {
        let (store, text) = match (embedded(path), Store::Disk.read(path)) {
            (_, Ok(text)) => (Store::Disk, text),
            (Some(text), Err(_)) => (Store::Embedded, text.to_string()),
            (None, Err(e)) => {
                return Err(ConfigError {
                    file: path.to_path_buf(),
                    key: None,
                    line: None,
                    message: format!("cannot read: {e}"),
                })
            }
        };
        let dir = path.parent().unwrap_or(Path::new("")).to_path_buf();
        self.add_text(&text, path, store, &dir, &mut Vec::new())
    }

    /// Overlays a named variant (`rt_config/profiles/variants/NAME.toml`), or a variant file
    /// when `name` is a path ending in `.toml`.
    pub fn add_variant(&mut self, name: &str) -> Result<(), ConfigError> {
        if name.ends_with(".toml") {
            return self.add_file(Path::new(name));
        }
        let path = Path::new(crate::PROFILES_DIR)
            .join("variants")
            .join(format!("{name}.toml"));
        if embedded(&path).is_none() {
            return Err(ConfigError {
                file: path,
                key: None,
                line: None,
                message: format!(
                    "no such variant; known: {}",
                    crate::variant_names().join(", ")
                ),
            });
        }
        self.add_file(&path)
    }

    fn add_text(
        &mut self,
        text: &str,
        origin: &Path,
        store: Store,
        dir: &Path,
        stack: &mut Vec<PathBuf>,
    ) -> Result<(), ConfigError> {
        let (overlay, includes) = Overlay::parse(text, origin)?;
        stack.push(origin.to_path_buf());
        for (include, line) in includes {
            let at = |message: String| ConfigError {
                file: origin.to_path_buf(),
                key: Some("include".into()),
                line: Some(line),
                message,
            };
            let path = store.resolve(&dir.join(&include));
            if stack.iter().any(|p| store.resolve(p) == path) {
                return Err(at(format!("'{include}' includes itself (a cycle)")));
            }
            let text = store
                .read(&path)
                .map_err(|e| at(format!("'{}': {e}", path.display())))?;
            let inner_dir = path.parent().unwrap_or(Path::new("")).to_path_buf();
            self.add_text(&text, &path, store, &inner_dir, stack)?;
        }
        stack.pop();
        self.apply(&overlay)
    }

    /// Merges one layer on top: its removals, then its values, then its appends.
    pub fn apply(&mut self, o: &Overlay) -> Result<(), ConfigError> {
        for (i, process) in o.requires.iter().enumerate() {
            let section = self.table.get(process).and_then(toml::Value::as_table);
            let enabled = section
                .and_then(|s| s.get("enabled"))
                .and_then(toml::Value::as_bool);
            if section.is_none() || enabled == Some(false) {
                return Err(o.error_at(
                    Some("requires"),
                    o.line(&format!("requires[{i}]")),
                    format!(
                        "needs process '{process}', which the configuration below does not run"
                    ),
                ));
            }
        }
        for (i, path) in o.remove.iter().enumerate() {
            let key = format!("remove[{i}]");
            if take(&mut self.table, path).is_none() {
                return Err(o.error_at(
                    Some(path),
                    o.line(&key),
                    "nothing to remove: no such key below this layer".into(),
                ));
            }
            self.origins.drop_under(path);
        }
        for (i, path) in o.replace.iter().enumerate() {
            if get_in(&o.set, path).is_none() {
                return Err(o.error_at(
                    Some(path),
                    o.line(&format!("replace[{i}]")),
                    "replaced but given no value in this layer".into(),
                ));
            }
            take(&mut self.table, path);
            self.origins.drop_under(path);
        }
        merge(&mut self.table, &o.set, "", o, &mut self.origins);
        append(&mut self.table, &o.append, "", o, &mut self.origins)
    }

    /// The merged configuration as one TOML table (what `cinepilot sim` writes out).
    pub fn table(&self) -> &toml::Table {
        &self.table
    }

    /// The value at a dotted path of the merged configuration.
    pub fn get(&self, path: &str) -> Option<&toml::Value> {
        get_in(&self.table, path)
    }

    /// Where each value came from.
    pub fn origins(&self) -> &Origins {
        &self.origins
    }

    /// The file the first layer was read from.
    pub fn source(&self) -> &Path {
        &self.source
    }

    /// The merged configuration typed and validated, errors naming the layer that set the key.
    pub fn config(&self) -> Result<crate::SystemConfig, ConfigError> {
        crate::load::typed(self)
    }
}

fn get_in<'a>(table: &'a toml::Table, path: &str) -> Option<&'a toml::Value> {
    let mut parts = path.split('.');
    let first = table.get(parts.next()?)?;
    parts.try_fold(first, |v, k| v.as_table()?.get(k))
}

/// Removes the value at `path`; `None` when there was none.
fn take(table: &mut toml::Table, path: &str) -> Option<toml::Value> {
    let (parents, last) = match path.rsplit_once('.') {
        Some((p, l)) => (Some(p), l),
        None => (None, path),
    };
    let mut t = table;
    for k in parents.into_iter().flat_map(|p| p.split('.')) {
        t = t.get_mut(k)?.as_table_mut()?;
    }
    t.remove(last)
}

/// Records `origin` for `path` and for everything inside `value`.
fn record(path: &str, file_path: &str, value: &toml::Value, o: &Overlay, origins: &mut Origins) {
    origins.0.insert(path.to_string(), o.origin_of(file_path));
    match value {
        toml::Value::Table(t) => {
            for (k, v) in t {
                record(&join(path, k), &join(file_path, k), v, o, origins);
            }
        }
        toml::Value::Array(items) => {
            for (i, v) in items.iter().enumerate() {
                let (p, f) = (format!("{path}[{i}]"), format!("{file_path}[{i}]"));
                record(&p, &f, v, o, origins);
            }
        }
        _ => {}
    }
}

fn merge(
    into: &mut toml::Table,
    from: &toml::Table,
    prefix: &str,
    o: &Overlay,
    origins: &mut Origins,
) {
    for (k, v) in from {
        let path = join(prefix, k);
        match (into.get_mut(k), v) {
            (Some(toml::Value::Table(old)), toml::Value::Table(new)) => {
                merge(old, new, &path, o, origins)
            }
            _ => {
                origins.drop_under(&path);
                record(&path, &path, v, o, origins);
                into.insert(k.clone(), v.clone());
            }
        }
    }
}

fn append(
    into: &mut toml::Table,
    from: &toml::Table,
    prefix: &str,
    o: &Overlay,
    origins: &mut Origins,
) -> Result<(), ConfigError> {
    for (k, v) in from {
        let path = join(prefix, k);
        let file_key = format!("append.{path}");
        match v {
            toml::Value::Table(t) => {
                let inner = into
                    .entry(k.clone())
                    .or_insert_with(|| toml::Table::new().into());
                let inner = inner.as_table_mut().ok_or_else(|| {
                    o.error_at(
                        Some(&path),
                        o.line(&file_key),
                        "is not a table below".into(),
                    )
                })?;
                append(inner, t, &path, o, origins)?;
            }
            toml::Value::Array(items) => {
                let list = into
                    .entry(k.clone())
                    .or_insert_with(|| toml::Value::Array(Vec::new()));
                let list = list.as_array_mut().ok_or_else(|| {
                    o.error_at(Some(&path), o.line(&file_key), "is not a list below".into())
                })?;
                for (i, item) in items.iter().enumerate() {
                    if !list.contains(item) {
                        let p = format!("{path}[{}]", list.len());
                        record(&p, &format!("{file_key}[{i}]"), item, o, origins);
                        list.push(item.clone());
                    }
                }
            }
            _ => {
                return Err(o.error_at(
                    Some(&path),
                    o.line(&file_key),
                    "append takes a list (`outputs = [\"topic\"]`)".into(),
                ))
            }
        }
    }
    Ok(())
}

#[cfg(test)]
#[path = "layer_tests.rs"]
mod tests;
