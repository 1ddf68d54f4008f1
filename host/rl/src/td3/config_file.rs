//! A config file and the files it extends: `extends = "BASE.toml"`, a
//! top-level key before any table, names a base config relative to the
//! file; the file's values replace the base's, table by table, and arrays
//! whole. So a trial config holds only what it changes. Each file is
//! checked on its own first (syntax, keys, types), so an error names the
//! file and the line it is on; the merged config is then validated as a
//! whole.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use toml::Table;

use super::Td3Config;

/// The top-level key that names a base config.
pub const EXTENDS_KEY: &str = "extends";

/// A TOML error in `text` (from the file `name`), with its line when the
/// parser gives a position.
pub(super) fn toml_error(e: &toml::de::Error, text: &str, name: &str) -> anyhow::Error {
    match e.span() {
        Some(s) => {
            let line = text[..s.start.min(text.len())].matches('\n').count() + 1;
            anyhow!("{name}, line {line}: {}", e.message())
        }
        None => anyhow!("{name}: {}", e.message()),
    }
}

/// The base `text` names (`None` if it extends nothing), with the text
/// that is left: the `extends` line blanked, so the line numbers stay.
fn split_extends(text: &str, name: &str) -> Result<(Option<String>, String)> {
    let mut base = None;
    let mut rest = Vec::new();
    let mut in_table = false;
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        in_table |= trimmed.starts_with('[');
        let is_extends = trimmed
            .strip_prefix(EXTENDS_KEY)
            .is_some_and(|r| r.trim_start().starts_with('='));
        if !is_extends {
            rest.push(line);
            continue;
        }
        let line_no = i + 1;
        if in_table || base.is_some() {
            bail!(
                "{name}, line {line_no}: `{EXTENDS_KEY}` must be given once, at the top level before any table"
            );
        }
        let value = toml::from_str::<Table>(line).map_err(|e| toml_error(&e, line, name))?;
        match value.get(EXTENDS_KEY) {
            Some(toml::Value::String(s)) => base = Some(s.clone()),
            _ => bail!("{name}, line {line_no}: `{EXTENDS_KEY}` must be a path in quotes"),
        }
        rest.push("");
    }
    Ok((base, rest.join("\n")))
}

/// Replace `base`'s values by `over`'s, descending into tables.
fn merge(base: &mut Table, over: Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("cannot read config {}", path.display()))
}

/// The merged table of `path` (whose text is `text`) and every file it
/// extends, and whether it extends one; `chain` holds the files on the way
/// here (a file that comes back is an error).
fn resolve(path: &Path, text: &str, chain: &mut Vec<PathBuf>) -> Result<(Table, bool)> {
    let name = path.display().to_string();
    let (base, own) = split_extends(text, &name)?;
    toml::from_str::<Td3Config>(&own).map_err(|e| toml_error(&e, &own, &name))?;
    let own: Table = toml::from_str(&own).map_err(|e| toml_error(&e, &own, &name))?;
    let Some(base) = base else {
        return Ok((own, false));
    };
    let base_path = path.parent().unwrap_or(Path::new(".")).join(&base);
    let key = base_path.canonicalize().with_context(|| {
        format!(
            "{name}: cannot read the config it extends, {}",
            base_path.display()
        )
    })?;
    if chain.contains(&key) {
        bail!(
            "{name} extends {}, which extends it again",
            base_path.display()
        );
    }
    chain.push(key);
    let (mut table, _) = resolve(&base_path, &read(&base_path)?, chain)
        .with_context(|| format!("the base config of {name}"))?;
    chain.pop();
    merge(&mut table, own);
    Ok((table, true))
}

/// The config of `path`, its bases merged in, checked; with the file's own
/// text when it extends nothing (`None`: the text alone is not the whole
/// config).
pub(super) fn load(path: &Path) -> Result<(Td3Config, Option<String>)> {
    let name = path.display().to_string();
    let text = read(path)?;
    let mut chain = vec![path
        .canonicalize()
        .with_context(|| format!("cannot read config {name}"))?];
    let (table, extends) = resolve(path, &text, &mut chain)?;
    let cfg: Td3Config = toml::Value::Table(table)
        .try_into()
        .map_err(|e: toml::de::Error| {
            anyhow!("{name} with the configs it extends: {}", e.message())
        })?;
    cfg.validate()
        .with_context(|| format!("{name}: invalid config"))?;
    Ok((cfg, (!extends).then_some(text)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn a_file_overrides_its_base_table_by_table() {
        let dir = tempfile::tempdir().unwrap();
        write(
            dir.path(),
            "base.toml",
            "batch_size = 64\ngamma = 0.9\n[env]\ntime_gaps_s = [1.0, 2.0]\n",
        );
        std::fs::create_dir(dir.path().join("trials")).unwrap();
        let trial = write(
            &dir.path().join("trials"),
            "t.toml",
            "# a trial\nextends = \"../base.toml\"\ngamma = 0.95\n[env]\ntime_gaps_s = [1.5]\n",
        );
        let (c, own) = load(&trial).unwrap();
        let mut expected = Td3Config::default();
        (expected.batch_size, expected.gamma) = (64, 0.95);
        expected.env.time_gaps_s = vec![1.5];
        assert_eq!(c, expected);
        assert!(
            own.is_none(),
            "the trial's text alone is not the whole config"
        );
    }

    #[test]
    fn errors_name_the_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let base = write(
            dir.path(),
            "base.toml",
            "batch_size = 64\n\ngamma = \"x\"\n",
        );
        let trial = write(
            dir.path(),
            "t.toml",
            "extends = \"base.toml\"\ntau = 0.01\n",
        );
        let e = format!("{:#}", load(&trial).unwrap_err());
        assert!(
            e.contains(&base.display().to_string()) && e.contains("line 3"),
            "{e}"
        );

        let bad_key = write(dir.path(), "k.toml", "extends = \"t.toml\"\n\nbatch = 1\n");
        let e = format!("{:#}", load(&bad_key).unwrap_err());
        assert!(e.contains("k.toml, line 3"), "{e}");

        let late = write(dir.path(), "late.toml", "[env]\nextends = \"base.toml\"\n");
        let e = format!("{:#}", load(&late).unwrap_err());
        assert!(e.contains("line 2") && e.contains("top level"), "{e}");

        let missing = write(dir.path(), "m.toml", "extends = \"nowhere.toml\"\n");
        let e = format!("{:#}", load(&missing).unwrap_err());
        assert!(e.contains("nowhere.toml"), "{e}");

        write(dir.path(), "a.toml", "extends = \"b.toml\"\n");
        let b = write(dir.path(), "b.toml", "extends = \"a.toml\"\n");
        let e = format!("{:#}", load(&b).unwrap_err());
        assert!(e.contains("extends it again"), "{e}");

        // Values valid only together are checked after the merge, not per file.
        write(dir.path(), "p.toml", "buffer_size = 3000000\n");
        let ok = write(
            dir.path(),
            "w.toml",
            "extends = \"p.toml\"\nbatch_size = 2000000\n",
        );
        assert_eq!(load(&ok).unwrap().0.batch_size, 2_000_000);
        let alone = write(dir.path(), "w2.toml", "batch_size = 2000000\n");
        assert!(format!("{:#}", load(&alone).unwrap_err()).contains("buffer_size"));
    }
}
