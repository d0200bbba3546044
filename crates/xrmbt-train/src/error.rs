//! What the command line reports when something goes wrong: like `xrmbt_sim::Error`, a message
//! names the file and what was wrong with it. The file helpers below keep the path with every
//! I/O error.

use std::path::{Path, PathBuf};

#[derive(Debug)]
pub enum Error {
    /// Reading or writing a file failed.
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A file was read but what it holds is wrong (JSON, weights, a checkpoint, a recording).
    Content { path: PathBuf, message: String },
    /// Reading or simulating motion data (its error names the file).
    Sim(xrmbt_sim::Error),
    /// Arguments, settings or data that do not fit, said in words.
    Invalid(String),
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub fn content(path: &Path, message: impl std::fmt::Display) -> Self {
        Error::Content {
            path: path.to_path_buf(),
            message: message.to_string(),
        }
    }
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Error::Content { path, message } => write!(f, "{}: {message}", path.display()),
            Error::Sim(e) => e.fmt(f),
            Error::Invalid(message) => f.write_str(message),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Io { source, .. } => Some(source),
            Error::Sim(e) => Some(e),
            _ => None,
        }
    }
}

impl From<xrmbt_sim::Error> for Error {
    fn from(e: xrmbt_sim::Error) -> Self {
        Error::Sim(e)
    }
}

impl From<String> for Error {
    fn from(message: String) -> Self {
        Error::Invalid(message)
    }
}

impl From<&str> for Error {
    fn from(message: &str) -> Self {
        Error::Invalid(message.to_string())
    }
}

pub fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

pub fn read_to_string(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| Error::io(path, e))
}

pub fn write(path: &Path, contents: impl AsRef<[u8]>) -> Result<()> {
    std::fs::write(path, contents).map_err(|e| Error::io(path, e))
}

pub fn create_dir_all(path: &Path) -> Result<()> {
    std::fs::create_dir_all(path).map_err(|e| Error::io(path, e))
}

/// A JSON file as `T`; a parse error names the file, line and column.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    serde_json::from_str(&read_to_string(path)?).map_err(|e| Error::content(path, e))
}

/// `value` as pretty JSON.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let json = serde_json::to_string_pretty(value).map_err(|e| Error::content(path, e))?;
    write(path, json)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_the_file_and_what_was_wrong() {
        let dir = std::env::temp_dir().join(format!("xrmbt-error-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let missing = dir.join("missing.json");
        let e = read_json::<serde_json::Value>(&missing).unwrap_err();
        assert!(matches!(e, Error::Io { .. }));
        assert!(e
            .to_string()
            .starts_with(&format!("{}: ", missing.display())));

        let broken = dir.join("broken.json");
        std::fs::write(&broken, "{\n  \"batch\": 64,\n  oops\n}").unwrap();
        let e = read_json::<serde_json::Value>(&broken).unwrap_err();
        let message = e.to_string();
        assert!(
            message.starts_with(&format!("{}: ", broken.display())),
            "{message}"
        );
        assert!(message.contains("line 3"), "{message}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
