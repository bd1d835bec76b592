//! Stage's worldfile language: comments, strings, numbers, tuples, `include`, `define` with
//! inheritance, and nested entities. It reads the text into a tree of entities with their
//! properties; what the properties mean is `stage_world`'s business.
//!
//! The semantics follow Stage's reader: one pass in file order, an `include` read in place
//! (relative to the including file), a `define NAME BASE ( … )` that later entities may name, an
//! entity of a defined type being its definition's properties and children with the entity's own
//! body applied over them (a property set again replaces the inherited value; children add).

use crate::error::{Error, Result};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The model types Stage itself provides (Stage 4 and the Stage 3 names still found in worlds);
/// every other type must be `define`d before it is used.
pub const BUILTIN_TYPES: [&str; 18] = [
    "model",
    "position",
    "ranger",
    "sensor",
    "laser",
    "fiducial",
    "camera",
    "blobfinder",
    "gripper",
    "actuator",
    "blinkenlight",
    "bumper",
    "lightindicator",
    "wifi",
    "speech",
    "loadcell",
    "block",
    "window",
];

/// Largest include depth and definition chain; a cycle hits it instead of the stack's end.
const MAX_DEPTH: usize = 64;
/// Largest worldfile (bytes): worldfiles are small; a huge one is not a worldfile.
const MAX_FILE_BYTES: u64 = 16 << 20;

/// Where something was written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// The file.
    pub file: PathBuf,
    /// Its line (from 1).
    pub line: usize,
}

impl std::fmt::Display for Location {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.file.display(), self.line)
    }
}

/// One value of a property.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// A number.
    Number(f64),
    /// A quoted string.
    Text(String),
    /// A bare word.
    Word(String),
}

/// A property: `name value` or `name [ v1 v2 … ]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Property {
    /// Its values (one for a scalar).
    pub values: Vec<Value>,
    /// True when written as a tuple `[ … ]`.
    pub tuple: bool,
    /// Where it was set (the last setting, for an inherited one overridden).
    pub at: Location,
}

/// An entity (a model, a sensor, a block, the window, or the world itself at the root).
#[derive(Debug, Clone, PartialEq)]
pub struct Entity {
    /// Stage's own type it derives from (`position`, `ranger`, `model`, …).
    pub kind: String,
    /// The type names from the one written down to `kind` (`pioneer2dx`, …, `position`).
    pub lineage: Vec<String>,
    /// Properties in the order first set.
    pub properties: Vec<(String, Property)>,
    /// Nested entities, inherited ones first.
    pub children: Vec<Entity>,
    /// Where the entity was written.
    pub at: Location,
}

impl Entity {
    /// The property `name`, if set here or inherited.
    pub fn get(&self, name: &str) -> Option<&Property> {
        self.properties
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, p)| p)
    }

    fn set(&mut self, name: &str, property: Property) {
        match self.properties.iter_mut().find(|(n, _)| n == name) {
            Some((_, p)) => *p = property,
            None => self.properties.push((name.to_string(), property)),
        }
    }
}

/// A read worldfile: the root entity holds the top-level settings and models.
#[derive(Debug, Clone)]
pub struct Worldfile {
    /// The file named by the user.
    pub path: PathBuf,
    /// The top level.
    pub root: Entity,
}

impl Worldfile {
    /// Reads `path` and everything it includes.
    pub fn load(path: &Path) -> Result<Self> {
        Self::read(path, |reader| reader.read_file(path, None, 0))
    }

    /// Reads worldfile text; `path` names it in errors and anchors its includes.
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        Self::read(path, |reader| reader.parse_text(path, text, 0))
    }

    fn read(
        path: &Path,
        statements: impl FnOnce(&mut Reader) -> Result<Vec<Statement>>,
    ) -> Result<Self> {
        let mut reader = Reader::default();
        let mut root = Entity {
            kind: "world".into(),
            lineage: vec!["world".into()],
            properties: Vec::new(),
            children: Vec::new(),
            at: Location {
                file: path.to_path_buf(),
                line: 1,
            },
        };
        let statements = statements(&mut reader)?;
        reader.apply(&mut root, &statements, 0)?;
        Ok(Self {
            path: path.to_path_buf(),
            root,
        })
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Token {
    Word(String),
    Text(String),
    Number(f64),
    Open,
    Close,
    TupleOpen,
    TupleClose,
}

#[derive(Debug, Clone)]
enum Statement {
    Include(PathBuf, Location),
    Define {
        name: String,
        base: String,
        body: Vec<Statement>,
        at: Location,
    },
    Property(String, Property),
    Entity {
        kind: String,
        body: Vec<Statement>,
        at: Location,
    },
}

#[derive(Debug, Clone)]
struct Definition {
    base: String,
    body: Vec<Statement>,
}

#[derive(Default)]
struct Reader {
    definitions: HashMap<String, Definition>,
}

fn fail(at: &Location, message: impl std::fmt::Display) -> Error {
    Error::bad_input(&at.file, format!("line {}: {message}", at.line))
}

impl Reader {
    fn read_file(
        &mut self,
        path: &Path,
        from: Option<&Location>,
        depth: usize,
    ) -> Result<Vec<Statement>> {
        let missing = |what: String| match from {
            Some(at) => fail(at, what),
            None => Error::bad_input(path, what),
        };
        if depth > MAX_DEPTH {
            return Err(missing(format!(
                "includes nest deeper than {MAX_DEPTH} files (an include cycle?)"
            )));
        }
        let meta = std::fs::metadata(path)
            .map_err(|e| missing(format!("cannot read worldfile {}: {e}", path.display())))?;
        if meta.len() > MAX_FILE_BYTES {
            return Err(Error::bad_input(
                path,
                format!(
                    "{} bytes is too large for a worldfile (at most {MAX_FILE_BYTES})",
                    meta.len()
                ),
            ));
        }
        let bytes = std::fs::read(path)
            .map_err(|e| missing(format!("cannot read worldfile {}: {e}", path.display())))?;
        let text = String::from_utf8(bytes)
            .map_err(|_| Error::bad_input(path, "a worldfile is text, and this is not UTF-8"))?;
        self.parse_text(path, &text, depth)
    }

    fn parse_text(&mut self, path: &Path, text: &str, depth: usize) -> Result<Vec<Statement>> {
        let tokens = lex(path, text)?;
        let mut pos = 0;
        let statements = parse_block(path, &tokens, &mut pos, false)?;
        // Includes are read in place, so that their definitions precede what follows them.
        let mut out = Vec::with_capacity(statements.len());
        for s in statements {
            match s {
                Statement::Include(file, at) => {
                    let base = path.parent().unwrap_or(Path::new("."));
                    out.extend(self.read_file(&base.join(&file), Some(&at), depth + 1)?);
                }
                other => out.push(other),
            }
        }
        Ok(out)
    }

    /// Applies `statements` to `entity` in order: properties set, definitions recorded, nested
    /// entities built.
    fn apply(&mut self, entity: &mut Entity, statements: &[Statement], depth: usize) -> Result<()> {
        for s in statements {
            match s {
                Statement::Include(_, at) => {
                    return Err(fail(at, "`include` is allowed only at the top level"));
                }
                Statement::Define {
                    name,
                    base,
                    body,
                    at,
                } => {
                    if BUILTIN_TYPES.contains(&name.as_str()) {
                        // Stage lets a world call a model `block`; the name then means the model.
                        if name != "block" {
                            return Err(fail(
                                at,
                                format!(
                                    "`{name}` is one of Stage's own types and cannot be redefined"
                                ),
                            ));
                        }
                    }
                    self.definitions.insert(
                        name.clone(),
                        Definition {
                            base: base.clone(),
                            body: body.clone(),
                        },
                    );
                }
                Statement::Property(name, p) => entity.set(name, p.clone()),
                Statement::Entity { kind, body, at } => {
                    let child = self.instantiate(kind, body, at, depth)?;
                    entity.children.push(child);
                }
            }
        }
        Ok(())
    }

    fn instantiate(
        &mut self,
        kind: &str,
        body: &[Statement],
        at: &Location,
        depth: usize,
    ) -> Result<Entity> {
        if depth > MAX_DEPTH {
            return Err(fail(
                at,
                format!("`{kind}` derives through more than {MAX_DEPTH} definitions (a cycle?)"),
            ));
        }
        let mut entity = match self.definitions.get(kind).cloned() {
            Some(def) => {
                let mut base = self.instantiate(&def.base, &def.body, at, depth + 1)?;
                base.lineage.insert(0, kind.to_string());
                base
            }
            None if BUILTIN_TYPES.contains(&kind) => Entity {
                kind: kind.to_string(),
                lineage: vec![kind.to_string()],
                properties: Vec::new(),
                children: Vec::new(),
                at: at.clone(),
            },
            None => {
                return Err(fail(
                    at,
                    format!(
                        "unknown model type `{kind}` (neither one of Stage's own types nor defined before this line)"
                    ),
                ));
            }
        };
        entity.at = at.clone();
        self.apply(&mut entity, body, depth + 1)?;
        Ok(entity)
    }
}

fn lex(path: &Path, text: &str) -> Result<Vec<(Token, usize)>> {
    let mut tokens = Vec::new();
    let bytes = text.as_bytes();
    let mut i = 0;
    let mut line = 1;
    let here = |line| Location {
        file: path.to_path_buf(),
        line,
    };
    while i < bytes.len() {
        let c = bytes[i];
        match c {
            b'\n' => {
                line += 1;
                i += 1;
            }
            b' ' | b'\t' | b'\r' => i += 1,
            b'#' => {
                while i < bytes.len() && bytes[i] != b'\n' {
                    i += 1;
                }
            }
            b'(' => {
                tokens.push((Token::Open, line));
                i += 1;
            }
            b')' => {
                tokens.push((Token::Close, line));
                i += 1;
            }
            b'[' => {
                tokens.push((Token::TupleOpen, line));
                i += 1;
            }
            b']' => {
                tokens.push((Token::TupleClose, line));
                i += 1;
            }
            b'"' => {
                let start = i + 1;
                let mut end = start;
                while end < bytes.len() && bytes[end] != b'"' {
                    if bytes[end] == b'\n' {
                        return Err(fail(&here(line), "a string runs past the end of its line"));
                    }
                    end += 1;
                }
                if end >= bytes.len() {
                    return Err(fail(&here(line), "a string is not closed"));
                }
                tokens.push((Token::Text(text[start..end].to_string()), line));
                i = end + 1;
            }
            c if c.is_ascii_digit() || matches!(c, b'-' | b'+' | b'.') => {
                let start = i;
                while i < bytes.len()
                    && (bytes[i].is_ascii_alphanumeric() || matches!(bytes[i], b'-' | b'+' | b'.'))
                {
                    i += 1;
                }
                let word = &text[start..i];
                let n: f64 = word
                    .parse()
                    .map_err(|_| fail(&here(line), format!("`{word}` is not a number")))?;
                if !n.is_finite() {
                    return Err(fail(
                        &here(line),
                        format!("`{word}` is not a finite number"),
                    ));
                }
                tokens.push((Token::Number(n), line));
            }
            c if c.is_ascii_alphabetic() || c == b'_' => {
                let start = i;
                while i < bytes.len()
                    && (bytes[i].is_ascii_alphanumeric() || matches!(bytes[i], b'_' | b'.' | b'-'))
                {
                    i += 1;
                }
                // An indexed property (`point[0]`, `bpose[1]`) is one name.
                if i < bytes.len() && bytes[i] == b'[' {
                    let mut j = i + 1;
                    while j < bytes.len() && bytes[j].is_ascii_digit() {
                        j += 1;
                    }
                    if j > i + 1 && j < bytes.len() && bytes[j] == b']' {
                        i = j + 1;
                    }
                }
                tokens.push((Token::Word(text[start..i].to_string()), line));
            }
            _ => {
                let ch = text[i..].chars().next().unwrap_or('?');
                return Err(fail(&here(line), format!("unexpected character `{ch}`")));
            }
        }
    }
    Ok(tokens)
}

fn parse_block(
    path: &Path,
    tokens: &[(Token, usize)],
    pos: &mut usize,
    nested: bool,
) -> Result<Vec<Statement>> {
    let at = |line: usize| Location {
        file: path.to_path_buf(),
        line,
    };
    let last_line = tokens.last().map_or(1, |t| t.1);
    let mut out = Vec::new();
    while *pos < tokens.len() {
        let (token, line) = &tokens[*pos];
        let line = *line;
        match token {
            Token::Close if nested => {
                *pos += 1;
                return Ok(out);
            }
            Token::Word(word) => {
                *pos += 1;
                let next = tokens.get(*pos).map(|t| &t.0);
                match (word.as_str(), next) {
                    ("include", Some(Token::Text(file))) => {
                        if nested {
                            return Err(fail(
                                &at(line),
                                "`include` is allowed only at the top level",
                            ));
                        }
                        out.push(Statement::Include(PathBuf::from(file), at(line)));
                        *pos += 1;
                    }
                    ("include", _) => {
                        return Err(fail(&at(line), "`include` needs a quoted file name"));
                    }
                    ("define", _) => {
                        let name = expect_word(path, tokens, pos, "a name after `define`")?;
                        let base =
                            expect_word(path, tokens, pos, "the base type of the definition")?;
                        expect_open(path, tokens, pos, &name)?;
                        let body = parse_block(path, tokens, pos, true)?;
                        out.push(Statement::Define {
                            name,
                            base,
                            body,
                            at: at(line),
                        });
                    }
                    (_, Some(Token::Open)) => {
                        *pos += 1;
                        let body = parse_block(path, tokens, pos, true)?;
                        out.push(Statement::Entity {
                            kind: word.clone(),
                            body,
                            at: at(line),
                        });
                    }
                    (_, Some(Token::TupleOpen)) => {
                        *pos += 1;
                        let mut values = Vec::new();
                        loop {
                            match tokens.get(*pos) {
                                Some((Token::TupleClose, _)) => {
                                    *pos += 1;
                                    break;
                                }
                                Some((t, l)) => {
                                    values.push(value_of(t).ok_or_else(|| {
                                        fail(
                                            &at(*l),
                                            format!(
                                                "`{word}`: a tuple holds numbers and strings only"
                                            ),
                                        )
                                    })?);
                                    *pos += 1;
                                }
                                None => {
                                    return Err(fail(
                                        &at(line),
                                        format!("the tuple of `{word}` is not closed with `]`"),
                                    ));
                                }
                            }
                        }
                        out.push(Statement::Property(
                            word.clone(),
                            Property {
                                values,
                                tuple: true,
                                at: at(line),
                            },
                        ));
                    }
                    (_, Some(t)) if value_of(t).is_some() => {
                        let value = value_of(t).expect("checked");
                        *pos += 1;
                        out.push(Statement::Property(
                            word.clone(),
                            Property {
                                values: vec![value],
                                tuple: false,
                                at: at(line),
                            },
                        ));
                    }
                    _ => {
                        return Err(fail(
                            &at(line),
                            format!("`{word}` needs a value, a tuple `[ … ]` or a body `( … )`"),
                        ));
                    }
                }
            }
            Token::Close => return Err(fail(&at(line), "a `)` closes nothing")),
            Token::TupleClose => return Err(fail(&at(line), "a `]` closes nothing")),
            other => {
                return Err(fail(
                    &at(line),
                    format!(
                        "expected a property or a model name, found {}",
                        describe(other)
                    ),
                ));
            }
        }
    }
    if nested {
        return Err(fail(
            &at(last_line),
            "a `(` is not closed before the end of the file",
        ));
    }
    Ok(out)
}

fn value_of(t: &Token) -> Option<Value> {
    match t {
        Token::Number(n) => Some(Value::Number(*n)),
        Token::Text(s) => Some(Value::Text(s.clone())),
        Token::Word(w) => Some(Value::Word(w.clone())),
        _ => None,
    }
}

fn describe(t: &Token) -> String {
    match t {
        Token::Word(w) => format!("`{w}`"),
        Token::Text(s) => format!("the string \"{s}\""),
        Token::Number(n) => format!("the number {n}"),
        Token::Open => "`(`".into(),
        Token::Close => "`)`".into(),
        Token::TupleOpen => "`[`".into(),
        Token::TupleClose => "`]`".into(),
    }
}

fn expect_word(
    path: &Path,
    tokens: &[(Token, usize)],
    pos: &mut usize,
    what: &str,
) -> Result<String> {
    let line = tokens.get(*pos).or(tokens.last()).map_or(1, |t| t.1);
    match tokens.get(*pos) {
        Some((Token::Word(w), _)) => {
            *pos += 1;
            Ok(w.clone())
        }
        _ => Err(fail(
            &Location {
                file: path.to_path_buf(),
                line,
            },
            format!("expected {what}"),
        )),
    }
}

fn expect_open(path: &Path, tokens: &[(Token, usize)], pos: &mut usize, name: &str) -> Result<()> {
    let line = tokens.get(*pos).or(tokens.last()).map_or(1, |t| t.1);
    match tokens.get(*pos) {
        Some((Token::Open, _)) => {
            *pos += 1;
            Ok(())
        }
        _ => Err(fail(
            &Location {
                file: path.to_path_buf(),
                line,
            },
            format!("the definition of `{name}` needs a body `( … )`"),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Worldfile> {
        Worldfile::parse(Path::new("t.world"), text)
    }

    #[test]
    fn definitions_inherit_and_instances_override() {
        let w = parse(
            r#"
# a comment
resolution 0.02
define laser1 ranger ( sensor( range [ 0 8 ] fov 180 samples 180 ) color "blue" )
define bot position
(
  size [0.44 0.38 0.22]  # trailing comment
  drive "diff"
  laser1( pose [ 0.1 0 0 0 ] )
)
bot( name "r0" pose [ -1 2 0 45 ] size [0.5 0.5 0.2] )
"#,
        )
        .unwrap();
        let root = &w.root;
        assert_eq!(
            root.get("resolution").unwrap().values,
            vec![Value::Number(0.02)]
        );
        assert_eq!(root.children.len(), 1);
        let bot = &root.children[0];
        assert_eq!(bot.kind, "position");
        assert_eq!(bot.lineage, vec!["bot", "position"]);
        assert_eq!(bot.at.line, 11);
        let size = &bot.get("size").unwrap().values;
        assert_eq!(
            size,
            &vec![Value::Number(0.5), Value::Number(0.5), Value::Number(0.2)]
        );
        assert_eq!(
            bot.get("drive").unwrap().values,
            vec![Value::Text("diff".into())]
        );
        let laser = &bot.children[0];
        assert_eq!(laser.kind, "ranger");
        assert_eq!(laser.children[0].kind, "sensor");
        assert_eq!(
            laser.children[0].get("samples").unwrap().values,
            vec![Value::Number(180.0)]
        );
    }

    #[test]
    fn indexed_properties_are_one_name() {
        let w = parse("model( block( points 2 point[0] [0 0] point[1] [1 1] ) )").unwrap();
        let block = &w.root.children[0].children[0];
        assert!(block.get("point[1]").is_some() && block.get("points").is_some());
    }

    #[test]
    fn errors_name_the_file_and_the_line() {
        let cases = [
            ("model(\n  pose [ 1 2\n", "line 2", "not closed"),
            (
                "robot( pose [0 0 0 0] )",
                "line 1",
                "unknown model type `robot`",
            ),
            ("model(\n size 1 2 )", "line 2", "expected a property"),
            ("model( name \"x )", "line 1", "string"),
            ("\n\nmodel( ) )", "line 3", "closes nothing"),
            ("model( pose [ 1 x( ] )", "line 1", "tuple"),
            ("define position model ( )", "line 1", "cannot be redefined"),
            ("include \"nowhere.inc\"", "line 1", "nowhere.inc"),
            ("size @", "line 1", "unexpected character"),
            ("define a b ( )\na( )", "line 2", "unknown model type `b`"),
        ];
        for (text, line, what) in cases {
            let err = parse(text).unwrap_err().to_string();
            assert!(
                err.starts_with("t.world: ") && err.contains(line) && err.contains(what),
                "{text:?}: {err}"
            );
        }
    }

    #[test]
    fn includes_are_read_relative_to_their_file() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("inc")).unwrap();
        std::fs::write(
            dir.path().join("inc/a.inc"),
            "include \"b.inc\"\ndefine bot position ( size [1 1] )\n",
        )
        .unwrap();
        std::fs::write(
            dir.path().join("inc/b.inc"),
            "define box model ( size [2 2] )\n",
        )
        .unwrap();
        std::fs::write(
            dir.path().join("w.world"),
            "include \"inc/a.inc\"\nbot( )\nbox( )\n",
        )
        .unwrap();
        let w = Worldfile::load(&dir.path().join("w.world")).unwrap();
        assert_eq!(w.root.children.len(), 2);
        assert_eq!(w.root.children[1].lineage, vec!["box", "model"]);
        std::fs::write(dir.path().join("loop.world"), "include \"loop.world\"\n").unwrap();
        let err = Worldfile::load(&dir.path().join("loop.world"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("cycle"), "{err}");
    }
}
