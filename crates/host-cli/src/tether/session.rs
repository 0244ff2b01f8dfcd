//! The Zenoh session across the tether: its configuration ([`zenoh_config`]), who may do
//! what at the bridge ([`Access`]), and the secret files it logs in with.

use anyhow::{Context as _, Result, anyhow, bail};
use std::path::{Path, PathBuf};

/// `user:password` from a file that only its owner can read.
///
/// # Errors
/// Unreadable, readable by others, or not one `user:password` line.
pub(crate) fn read_credentials(path: &Path) -> Result<(String, String)> {
    let text = read_private(path)?;
    let line = text.lines().map(str::trim).find(|l| !l.is_empty()).unwrap_or_default();
    match line.split_once(':') {
        Some((user, password)) if !user.is_empty() && !password.is_empty() => {
            Ok((user.to_owned(), password.to_owned()))
        }
        _ => bail!("{}: expected one line `user:password`", path.display()),
    }
}

/// The users of a Zenoh user/password dictionary (`user:password` per line).
///
/// # Errors
/// Unreadable, readable by others, a line without a user or a password, or no user.
pub(crate) fn dictionary_users(path: &Path) -> Result<Vec<String>> {
    let text = read_private(path)?;
    let mut users = Vec::new();
    for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        match line.split_once(':') {
            Some((user, password)) if !user.is_empty() && !password.is_empty() => users.push(user.to_owned()),
            _ => bail!("{} line {}: expected `user:password`", path.display(), n + 1),
        }
    }
    if users.is_empty() {
        bail!("{}: no user", path.display());
    }
    Ok(users)
}

/// A secret file's text, refused when its group or others may read it (as ssh does).
fn read_private(path: &Path) -> Result<String> {
    use std::os::unix::fs::PermissionsExt as _;
    let meta = std::fs::metadata(path).with_context(|| format!("cannot read {}", path.display()))?;
    if meta.permissions().mode() & 0o077 != 0 {
        bail!(
            "{}: others may read it (mode {:o}): `chmod 600 {}`",
            path.display(),
            meta.permissions().mode() & 0o777,
            path.display()
        );
    }
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

/// Who may do what at the bridge.
#[derive(Clone, Debug, Default)]
pub(crate) struct Access {
    /// The user/password dictionary every incoming link logs in with.
    pub(crate) users: Option<PathBuf>,
    /// The one user whose commands are served.
    pub(crate) operator: Option<String>,
    /// This end's own login (`--credentials`), for links it opens.
    pub(crate) credentials: Option<PathBuf>,
}

/// A Zenoh configuration: `mode` (`peer` or `client`) listening and connecting where told,
/// no multicast scouting (a tether is a point-to-point link; peers are named), logging in
/// and checking logins as `access` says.
///
/// # Errors
/// A secret file that cannot be used; a configuration Zenoh refuses.
pub(crate) fn zenoh_config(
    mode: &str,
    listen: &[String],
    connect: &[String],
    access: &Access,
) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    let json = |v: serde_json::Value| v.to_string();
    let set = |c: &mut zenoh::Config, key: &str, value: String| {
        c.insert_json5(key, &value).map_err(|e| anyhow!("zenoh configuration {key} = {value}: {e}"))
    };
    set(&mut c, "mode", json(mode.into()))?;
    set(&mut c, "listen/endpoints", json(listen.into()))?;
    set(&mut c, "connect/endpoints", json(connect.into()))?;
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    if let Some(path) = &access.credentials {
        let (user, password) = read_credentials(path)?;
        set(&mut c, "transport/auth/usrpwd/user", json(user.into()))?;
        set(&mut c, "transport/auth/usrpwd/password", json(password.into()))?;
    }
    if let Some(path) = &access.users {
        let users = dictionary_users(path)?;
        set(&mut c, "transport/auth/usrpwd/dictionary_file", json(path.display().to_string().into()))?;
        if let Some(operator) = &access.operator {
            if !users.contains(operator) {
                bail!("--operator {operator}: not a user of {}", path.display());
            }
            let others: Vec<&String> = users.iter().filter(|u| *u != operator).collect();
            // Everything is allowed but a query to (or a queryable on) the command keys
            // from a user other than the operator: those are dropped where they enter.
            if !others.is_empty() {
                let acl = serde_json::json!({
                    "enabled": true,
                    "default_permission": "allow",
                    "rules": [{
                        "id": "commands",
                        "messages": ["query", "declare_queryable"],
                        "flows": ["ingress"],
                        "permission": "deny",
                        "key_exprs": ["kraken/**"],
                    }],
                    "subjects": [{ "id": "not_the_operator", "usernames": others }],
                    "policies": [{ "rules": ["commands"], "subjects": ["not_the_operator"] }],
                });
                set(&mut c, "access_control", acl.to_string())?;
            }
        }
    } else if access.operator.is_some() {
        bail!("--operator needs --users: commands are served only to a user who logs in");
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn secrets_must_be_private_and_well_formed() {
        use std::os::unix::fs::PermissionsExt as _;
        let dir = tempfile::tempdir().unwrap();
        let file = |name: &str, text: &str, mode: u32| {
            let p = dir.path().join(name);
            std::fs::write(&p, text).unwrap();
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
            p
        };
        let ok = file("ok", "pilot:secret\n", 0o600);
        assert_eq!(read_credentials(&ok).unwrap(), ("pilot".into(), "secret".into()));
        let open = file("open", "pilot:secret\n", 0o644);
        assert!(read_credentials(&open).unwrap_err().to_string().contains("chmod 600"));
        assert!(read_credentials(&file("bad", "pilot\n", 0o600)).is_err());
        let dict = file("dict", "pilot:a\nviewer:b\n\n", 0o600);
        assert_eq!(dictionary_users(&dict).unwrap(), ["pilot", "viewer"]);
        assert!(
            dictionary_users(&file("d2", "pilot:a\n:b\n", 0o600)).unwrap_err().to_string().contains("line 2")
        );

        let access = |operator: Option<&str>| Access {
            users: Some(dict.clone()),
            operator: operator.map(str::to_owned),
            credentials: None,
        };
        assert!(zenoh_config("peer", &[], &[], &access(Some("pilot"))).is_ok());
        let err = zenoh_config("peer", &[], &[], &access(Some("nobody"))).unwrap_err().to_string();
        assert!(err.contains("not a user"), "{err}");
        let lone = Access { operator: Some("pilot".into()), ..Access::default() };
        assert!(zenoh_config("peer", &[], &[], &lone).unwrap_err().to_string().contains("--users"));
    }
}
