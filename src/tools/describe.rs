//! `goalspace describe agent|representation|env NAME --settings`: every setting of a plugin with
//! its default, its doc comment and, for a choice, the values allowed, as a TOML section a
//! manifest can start from.

use goalspace_core::Registry;
use goalspace_core::registry::Kind;
use serde_json::Value;

/// The schema a `$ref` points to (`#/$defs/Name`), or the schema itself.
fn deref<'a>(root: &'a Value, s: &'a Value) -> &'a Value {
    match s.get("$ref").and_then(|r| r.as_str()).and_then(|r| r.strip_prefix("#/$defs/")) {
        Some(name) => root.get("$defs").and_then(|d| d.get(name)).unwrap_or(s),
        None => s,
    }
}

/// The values a choice allows (enum variants, `"auto"`), or what kind of value it takes.
fn allowed(root: &Value, s: &Value, out: &mut Vec<String>) {
    let s = deref(root, s);
    if let Some(c) = s.get("const") {
        out.push(c.to_string());
    }
    if let Some(e) = s.get("enum").and_then(|e| e.as_array()) {
        out.extend(e.iter().map(|v| v.to_string()));
    }
    for key in ["oneOf", "anyOf"] {
        for sub in s.get(key).and_then(|v| v.as_array()).into_iter().flatten() {
            let before = out.len();
            allowed(root, sub, out);
            if out.len() == before {
                match deref(root, sub).get("type").and_then(|t| t.as_str()) {
                    Some("number") => out.push("a number".into()),
                    Some("integer") => out.push("an integer".into()),
                    Some("boolean") => out.push("true or false".into()),
                    _ => {}
                }
            }
        }
    }
}

/// The doc comment of a setting: its own, else its type's.
fn doc(root: &Value, s: &Value) -> Option<String> {
    s.get("description")
        .or_else(|| deref(root, s).get("description"))
        .and_then(|d| d.as_str())
        .map(String::from)
}

/// Every setting of plugin `name` of `kind`, in declaration order, as commented TOML.
pub fn settings(reg: &Registry, kind: Kind, name: &str) -> anyhow::Result<String> {
    let (summary, schema) = reg.settings_schema(kind, name)?;
    let defaults = reg
        .resolve(kind, name, serde_json::json!({}))
        .map_err(|e| anyhow::anyhow!("{}", e.iter().map(|x| x.to_string()).collect::<Vec<_>>().join("; ")))?;
    let section = kind.section();
    let mut out = format!(
        "# {name}: {summary}\n# Every setting with its default (`goalspace check MANIFEST` resolves a manifest).\n[{section}]\nname = \"{name}\"\n"
    );
    let props = schema.get("properties").cloned().unwrap_or(Value::Null);
    for (k, v) in defaults.as_object().into_iter().flatten() {
        let prop = props.get(k).unwrap_or(&Value::Null);
        out.push('\n');
        match doc(&schema, prop) {
            Some(d) => {
                d.lines().for_each(|l| out.push_str(&format!("# {}\n", l.trim_end()).replace("#  ", "# ")))
            }
            None => out.push_str("# (undocumented)\n"),
        }
        let mut values = Vec::new();
        allowed(&schema, prop, &mut values);
        if values.len() > 1 {
            out.push_str(&format!("# allowed: {}\n", values.join(", ")));
        }
        out.push_str(&format!("{k} = {}\n", crate::config::json_to_toml(v)));
    }
    Ok(out)
}
