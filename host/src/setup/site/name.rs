//! Names that become MQTT topic levels: the site's name, its zones' names, a node's id. One rule
//! for all of them, so that a name can never widen a subscription or an ACL entry (the
//! wildcards `+` and `#`, the level separator `/`, spaces and control characters are out).
//! Uses std and `thiserror`.

/// The longest name of a topic level (site name, zone name, node id), in bytes.
pub const MAX_NAME_LEN: usize = 64;

/// Why a name cannot be a topic level.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    /// The name is empty.
    #[error("{what}: the name is empty")]
    Empty {
        /// What the name names: `node id`, `site name`, `zone name`.
        what: &'static str,
    },
    /// The name is longer than [`MAX_NAME_LEN`].
    #[error("{what} `{name}`: {len} bytes, at most {MAX_NAME_LEN} are allowed")]
    TooLong {
        /// What the name names: `node id`, `site name`, `zone name`.
        what: &'static str,
        /// The name given.
        name: String,
        /// Its length in bytes.
        len: usize,
    },
    /// The name holds a character that is not allowed in a topic level.
    #[error(
        "{what} `{name}`: {found:?} is not allowed (only letters, digits, `-` and `_`; \
         `+`, `#` and `/` would change the MQTT topic)"
    )]
    Character {
        /// What the name names: `node id`, `site name`, `zone name`.
        what: &'static str,
        /// The name given.
        name: String,
        /// The first character that is not allowed.
        found: char,
    },
}

/// Checks that `name` (of a `what`: `"site name"`, `"zone name"`, `"node id"`) can be one
/// MQTT topic level: 1 to [`MAX_NAME_LEN`] bytes of ASCII letters, digits, `-` and `_`.
pub fn check_level(what: &'static str, name: &str) -> Result<(), NameError> {
    if name.is_empty() {
        return Err(NameError::Empty { what });
    }
    if name.len() > MAX_NAME_LEN {
        return Err(NameError::TooLong {
            what,
            name: name.to_string(),
            len: name.len(),
        });
    }
    if let Some(found) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '-' || *c == '_'))
    {
        return Err(NameError::Character {
            what,
            name: name.to_string(),
            found,
        });
    }
    Ok(())
}
