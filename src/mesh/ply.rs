//! PLY input and output.
//!
//! # Written files
//!
//! [`write()`] and [`to_bytes`] produce, byte for byte deterministically:
//!
//! ```text
//! ply
//! format binary_little_endian 1.0          (or: format ascii 1.0)
//! comment written by pollen
//! comment region 0 = exine, 1 = aperture   (only if the mesh has labels)
//! element vertex N
//! property double x
//! property double y
//! property double z
//! property uchar region                    (only if the mesh has vertex labels)
//! element face F
//! property list uchar int vertex_indices
//! property uchar region                    (only if the mesh has face labels)
//! end_header
//! ```
//!
//! followed by the vertex and face records. Binary files store the coordinates bit-exactly;
//! ASCII files use Rust's shortest round-trip float formatting (`{:?}`), so reading them back
//! also gives bit-identical `f64` values. Lines end in `\n`.
//!
//! # Read files
//!
//! [`read()`] and [`read_bytes`] accept `ascii`, `binary_little_endian` and `binary_big_endian`
//! files with any of the PLY scalar types (`char uchar short ushort int uint float double` and
//! the aliases `int8 uint8 int16 uint16 int32 uint32 float32 float64`) for the coordinates, the
//! region labels and the face lists (`vertex_indices` or `vertex_index`). Everything else is
//! skipped: other vertex or face properties (normals, colours, texture coordinates, ...) and
//! whole other elements (`edge`, `material`, ...), wherever they appear. `comment` and `obj_info`
//! lines are ignored, and CRLF line endings are accepted in the header and in ASCII bodies.
//!
//! * Region labels: a scalar `region` property of `vertex` or `face` is read (0 = exine,
//!   anything else = aperture, see [`Region::from_code`]); without one the label vector stays
//!   empty.
//! * Faces must be triangles: a polygon with any other vertex count is rejected (the elastic
//!   model needs triangles, and silently triangulating would change the face numbering that the
//!   face labels refer to).
//! * A file without a `face` element gives a mesh without faces. Indices are checked to be in
//!   range; manifoldness is not checked here (use [`super::Topology::new`]).
//! * ASCII values are parsed at full `f64` precision whatever float width the header declares;
//!   integer properties accept integral values written as floats (`1.0`).
//! * Data after the last element (other than whitespace) is an error: it means the header counts
//!   do not match the data.
//!
//! Every malformed input gives an [`Error::Ply`] naming the file and the problem on one line;
//! no input makes the reader panic, and declared counts are never trusted for allocation beyond
//! what the file size allows.

use super::{Mesh, Region};
use crate::error::{Error, Result};
use std::ffi::OsString;
use std::fmt::Write as _;
use std::fs;
use std::io::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

/// Encoding of a written PLY file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PlyFormat {
    /// `format binary_little_endian 1.0`: compact and bit-exact. The default.
    #[default]
    BinaryLittleEndian,
    /// `format ascii 1.0`, with shortest round-trip float formatting (also bit-exact).
    Ascii,
}

/// Read a PLY file (ASCII or binary, either endianness). See the [module docs](self) for what is
/// accepted.
pub fn read(path: &Path) -> Result<Mesh> {
    let bytes = fs::read(path).map_err(|e| Error::io(path, e))?;
    read_bytes(&bytes, path)
}

/// Parse a PLY file held in memory. `path_for_errors` is only used to name the file in errors.
pub fn read_bytes(bytes: &[u8], path_for_errors: &Path) -> Result<Mesh> {
    parse(bytes).map_err(|reason| Error::Ply {
        path: path_for_errors.to_path_buf(),
        reason,
    })
}

/// Write a mesh (with region labels if it has them) atomically: the data goes to a hidden
/// temporary file in the same directory, which is synced and then renamed over `path`, so an
/// interrupted write never leaves a partial file under the final name.
///
/// The mesh is checked first (label counts, finite coordinates, indices in range); a mesh that
/// could not be read back gives an [`Error::Ply`] and nothing is written.
pub fn write(path: &Path, mesh: &Mesh, format: PlyFormat) -> Result<()> {
    check_writable(mesh).map_err(|reason| Error::Ply {
        path: path.to_path_buf(),
        reason: format!("not written: {reason}"),
    })?;
    write_atomic(path, &to_bytes(mesh, format))
}

/// Encode a mesh as PLY bytes (the same bytes [`write()`] puts in the file). Deterministic: the
/// same mesh and format always give the same bytes.
///
/// Non-finite coordinates are encoded as they are (the reader rejects them); use [`write()`] for a
/// checked write.
///
/// # Panics
///
/// If a label vector is non-empty but its length differs from the number of vertices or faces,
/// or if a face index exceeds `i32::MAX` (the `int` of the index list): both are caller bugs,
/// which [`write()`] reports as errors instead.
pub fn to_bytes(mesh: &Mesh, format: PlyFormat) -> Vec<u8> {
    if let Err(e) = mesh.check_labels() {
        panic!("ply::to_bytes: {e}");
    }
    let vlab = !mesh.vertex_region.is_empty();
    let flab = !mesh.face_region.is_empty();
    let mut header = String::new();
    header.push_str("ply\n");
    header.push_str(match format {
        PlyFormat::BinaryLittleEndian => "format binary_little_endian 1.0\n",
        PlyFormat::Ascii => "format ascii 1.0\n",
    });
    header.push_str("comment written by pollen\n");
    if vlab || flab {
        header.push_str("comment region 0 = exine, 1 = aperture\n");
    }
    // fmt::Write for String cannot fail.
    let _ = writeln!(header, "element vertex {}", mesh.positions.len());
    header.push_str("property double x\nproperty double y\nproperty double z\n");
    if vlab {
        header.push_str("property uchar region\n");
    }
    let _ = writeln!(header, "element face {}", mesh.faces.len());
    header.push_str("property list uchar int vertex_indices\n");
    if flab {
        header.push_str("property uchar region\n");
    }
    header.push_str("end_header\n");

    let index = |v: u32| -> i32 {
        match i32::try_from(v) {
            Ok(i) => i,
            Err(_) => panic!("ply::to_bytes: vertex index {v} does not fit the PLY int type"),
        }
    };
    match format {
        PlyFormat::BinaryLittleEndian => {
            let vsize = 24 + usize::from(vlab);
            let fsize = 13 + usize::from(flab);
            let mut out = Vec::with_capacity(
                header.len() + vsize * mesh.positions.len() + fsize * mesh.faces.len(),
            );
            out.extend_from_slice(header.as_bytes());
            for (i, p) in mesh.positions.iter().enumerate() {
                for c in p {
                    out.extend_from_slice(&c.to_le_bytes());
                }
                if vlab {
                    out.push(mesh.vertex_region[i] as u8);
                }
            }
            for (i, f) in mesh.faces.iter().enumerate() {
                out.push(3);
                for &v in f {
                    out.extend_from_slice(&index(v).to_le_bytes());
                }
                if flab {
                    out.push(mesh.face_region[i] as u8);
                }
            }
            out
        }
        PlyFormat::Ascii => {
            let mut s = header;
            for (i, p) in mesh.positions.iter().enumerate() {
                let _ = write!(s, "{:?} {:?} {:?}", p[0], p[1], p[2]);
                if vlab {
                    let _ = write!(s, " {}", mesh.vertex_region[i] as u8);
                }
                s.push('\n');
            }
            for (i, f) in mesh.faces.iter().enumerate() {
                let _ = write!(s, "3 {} {} {}", index(f[0]), index(f[1]), index(f[2]));
                if flab {
                    let _ = write!(s, " {}", mesh.face_region[i] as u8);
                }
                s.push('\n');
            }
            s.into_bytes()
        }
    }
}

/// The checks [`write()`] makes so that the file can be read back.
fn check_writable(mesh: &Mesh) -> std::result::Result<(), String> {
    mesh.check_labels().map_err(|e| e.to_string())?;
    mesh.check_finite().map_err(|e| e.to_string())?;
    let nv = mesh.positions.len();
    if nv > i32::MAX as usize + 1 {
        return Err(format!("{nv} vertices do not fit the PLY int index type"));
    }
    for (fi, f) in mesh.faces.iter().enumerate() {
        if let Some(&v) = f.iter().find(|&&v| v as usize >= nv) {
            return Err(format!(
                "face {fi} refers to vertex {v} but there are {nv} vertices"
            ));
        }
    }
    Ok(())
}

/// Write `bytes` to a hidden temporary file next to `path`, sync it, rename it over `path`.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let Some(file_name) = path.file_name() else {
        return Err(Error::io(
            path,
            std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file path"),
        ));
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let mut tmp_name = OsString::from(".");
    tmp_name.push(file_name);
    tmp_name.push(format!(
        ".{}-{}.tmp",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let tmp = dir.join(tmp_name);
    let attempt = || -> std::io::Result<()> {
        let mut file = fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        drop(file);
        fs::rename(&tmp, path)
    };
    if let Err(e) = attempt() {
        let _ = fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    // Make the rename itself durable where directories can be synced (best effort).
    if let Ok(d) = fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

// ------------------------------------------------------------------------------------------------
// Reader
// ------------------------------------------------------------------------------------------------

/// Internal result: the error is the one-line reason, the path is added by [`read_bytes`].
type R<T> = std::result::Result<T, String>;

/// A PLY scalar type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Scalar::I8 => "char",
            Scalar::U8 => "uchar",
            Scalar::I16 => "short",
            Scalar::U16 => "ushort",
            Scalar::I32 => "int",
            Scalar::U32 => "uint",
            Scalar::F32 => "float",
            Scalar::F64 => "double",
        }
    }

    fn is_int(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }

    /// Inclusive range of an integer type.
    fn int_range(self) -> (i64, i64) {
        match self {
            Scalar::I8 => (i8::MIN.into(), i8::MAX.into()),
            Scalar::U8 => (0, u8::MAX.into()),
            Scalar::I16 => (i16::MIN.into(), i16::MAX.into()),
            Scalar::U16 => (0, u16::MAX.into()),
            Scalar::I32 => (i32::MIN.into(), i32::MAX.into()),
            Scalar::U32 => (0, u32::MAX.into()),
            Scalar::F32 | Scalar::F64 => (i64::MIN, i64::MAX),
        }
    }
}

/// A value read from the body.
#[derive(Clone, Copy, Debug)]
enum Num {
    Int(i64),
    Float(f64),
}

impl Num {
    fn as_f64(self) -> f64 {
        match self {
            Num::Int(v) => v as f64,
            Num::Float(v) => v,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Encoding {
    Ascii,
    BinaryLe,
    BinaryBe,
}

#[derive(Clone, Copy, Debug)]
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
struct Property {
    name: String,
    kind: Kind,
}

#[derive(Debug)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Property>,
}

impl Element {
    /// "8597 vertices", "12 faces", "3 'edge' elements".
    fn describe(&self) -> String {
        match self.name.as_str() {
            "vertex" => format!("{} vertices", self.count),
            "face" => format!("{} faces", self.count),
            other => format!("{} '{}' elements", self.count, show(other)),
        }
    }

    /// Smallest number of body bytes one record can take, for capping allocations. A face's
    /// index list must hold three indices to be accepted.
    fn min_record_bytes(&self, encoding: Encoding, roles: &[Role]) -> usize {
        self.props
            .iter()
            .zip(roles)
            .map(|(p, &role)| match (encoding, p.kind, role) {
                // Each value is at least one character plus a separator or newline.
                (Encoding::Ascii, Kind::List { .. }, Role::Indices) => 8,
                (Encoding::Ascii, ..) => 2,
                (_, Kind::Scalar(t), _) => t.size(),
                (_, Kind::List { count, item }, Role::Indices) => count.size() + 3 * item.size(),
                (_, Kind::List { count, .. }, _) => count.size(),
            })
            .sum::<usize>()
            .max(1)
    }
}

#[derive(Debug)]
struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    /// Offset of the first body byte.
    body_start: usize,
    /// Number of header lines (for line numbers in ASCII bodies).
    lines: usize,
}

/// What the reader does with a property.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    X,
    Y,
    Z,
    Region,
    Indices,
    Skip,
}

/// A token or name for an error message: at most 40 characters, control characters escaped, so
/// the message stays on one line whatever the file contains.
fn show(s: &str) -> String {
    let mut out: String = s.chars().take(40).flat_map(char::escape_debug).collect();
    if s.chars().nth(40).is_some() {
        out.push_str("...");
    }
    out
}

fn parse(bytes: &[u8]) -> R<Mesh> {
    let header = parse_header(bytes)?;
    let roles = header
        .elements
        .iter()
        .map(roles_of)
        .collect::<R<Vec<_>>>()?;
    let body = bytes.get(header.body_start..).unwrap_or_default();
    let mesh = match header.encoding {
        Encoding::Ascii => read_body(&header, &roles, &mut AsciiBody::new(body, header.lines))?,
        Encoding::BinaryLe | Encoding::BinaryBe => read_body(
            &header,
            &roles,
            &mut BinaryBody {
                bytes: body,
                pos: 0,
                big: header.encoding == Encoding::BinaryBe,
            },
        )?,
    };
    let nv = mesh.positions.len();
    for (fi, f) in mesh.faces.iter().enumerate() {
        if let Some(&v) = f.iter().find(|&&v| v as usize >= nv) {
            return Err(format!(
                "face {fi} refers to vertex {v} but there are {nv} vertices"
            ));
        }
    }
    Ok(mesh)
}

fn parse_header(bytes: &[u8]) -> R<Header> {
    if !bytes.starts_with(b"ply") {
        return Err("not a PLY file (it does not start with 'ply')".into());
    }
    let mut pos = 0;
    let mut line_no = 0;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        if pos >= bytes.len() {
            return Err("header has no end_header".into());
        }
        let rest = &bytes[pos..];
        let (line, advance, terminated) = match rest.iter().position(|&b| b == b'\n') {
            Some(i) => (&rest[..i], i + 1, true),
            None => (rest, rest.len(), false),
        };
        pos += advance;
        line_no += 1;
        let Ok(text) = std::str::from_utf8(line) else {
            return Err(format!(
                "header line {line_no} is not text (header has no end_header?)"
            ));
        };
        if line_no == 1 {
            if text.trim_end() != "ply" {
                return Err("not a PLY file (the first line is not 'ply')".into());
            }
            continue;
        }
        let mut tokens = text.split_ascii_whitespace();
        let Some(keyword) = tokens.next() else {
            continue; // blank line
        };
        if !terminated && keyword != "end_header" {
            // The file ends inside the header: whatever the cut line says is not what the
            // writer meant (a format name cut to 'binary_little_end', a half number, ...).
            return Err(format!(
                "header truncated on line {line_no} (the file ends before end_header)"
            ));
        }
        let tokens: Vec<&str> = tokens.collect();
        match keyword {
            "end_header" => break,
            "comment" | "obj_info" => {}
            "format" => {
                if encoding.is_some() {
                    return Err(format!("second format line on header line {line_no}"));
                }
                let Some(&name) = tokens.first() else {
                    return Err(format!("format line {line_no} names no format"));
                };
                encoding = Some(match name {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::BinaryLe,
                    "binary_big_endian" => Encoding::BinaryBe,
                    other => {
                        return Err(format!(
                            "unknown format '{}' on header line {line_no}",
                            show(other)
                        ))
                    }
                });
            }
            "element" => {
                let [name, count] = tokens[..] else {
                    return Err(format!(
                        "malformed element line {line_no}: expected 'element <name> <count>'"
                    ));
                };
                let count: u64 = match count.parse() {
                    Ok(c) => c,
                    Err(_) if count.parse::<i64>().is_ok() => {
                        return Err(format!("{} count is negative: {count}", show(name)))
                    }
                    Err(_) => {
                        return Err(format!(
                            "{} count is not a number: '{}'",
                            show(name),
                            show(count)
                        ))
                    }
                };
                if (name == "vertex" || name == "face") && elements.iter().any(|e| e.name == name) {
                    return Err(format!("header has two '{name}' elements"));
                }
                if name == "vertex" && count > u64::from(u32::MAX) {
                    return Err(format!(
                        "vertex count {count} exceeds the supported maximum {}",
                        u32::MAX
                    ));
                }
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            "property" => {
                let Some(element) = elements.last_mut() else {
                    return Err(format!(
                        "property before any element on header line {line_no}"
                    ));
                };
                let scalar = |t: &str| {
                    Scalar::parse(t).ok_or_else(|| {
                        format!(
                            "unknown property type '{}' on header line {line_no}",
                            show(t)
                        )
                    })
                };
                let (kind, name) = match tokens[..] {
                    ["list", count, item, name] => {
                        let count = scalar(count)?;
                        if !count.is_int() {
                            return Err(format!(
                                "list '{}' has a non-integer count type {}",
                                show(name),
                                count.name()
                            ));
                        }
                        (
                            Kind::List {
                                count,
                                item: scalar(item)?,
                            },
                            name,
                        )
                    }
                    [t, name] if t != "list" => (Kind::Scalar(scalar(t)?), name),
                    _ => {
                        return Err(format!(
                            "malformed property line {line_no}: expected 'property <type> <name>' \
                             or 'property list <count type> <item type> <name>'"
                        ))
                    }
                };
                if element.props.iter().any(|p| p.name == name) {
                    return Err(format!(
                        "element '{}' has two properties named '{}'",
                        show(&element.name),
                        show(name)
                    ));
                }
                element.props.push(Property {
                    name: name.to_string(),
                    kind,
                });
            }
            other => {
                return Err(format!(
                    "unknown header keyword '{}' on line {line_no}",
                    show(other)
                ))
            }
        }
    }
    let Some(encoding) = encoding else {
        return Err("header has no format line".into());
    };
    if !elements.iter().any(|e| e.name == "vertex") {
        return Err("header has no vertex element".into());
    }
    Ok(Header {
        encoding,
        elements,
        body_start: pos,
        lines: line_no,
    })
}

/// Decide what to do with each property of an element, checking that the properties the reader
/// needs exist and have a usable shape.
fn roles_of(el: &Element) -> R<Vec<Role>> {
    let scalar_only = |p: &Property| match p.kind {
        Kind::Scalar(_) => Ok(()),
        Kind::List { .. } => Err(format!(
            "{} property '{}' is a list, expected a scalar",
            el.name, p.name
        )),
    };
    match el.name.as_str() {
        "vertex" => {
            let mut roles = Vec::with_capacity(el.props.len());
            for p in &el.props {
                let role = match p.name.as_str() {
                    "x" => Role::X,
                    "y" => Role::Y,
                    "z" => Role::Z,
                    "region" => Role::Region,
                    _ => Role::Skip,
                };
                if role != Role::Skip {
                    scalar_only(p)?;
                }
                roles.push(role);
            }
            for (role, axis) in [(Role::X, "x"), (Role::Y, "y"), (Role::Z, "z")] {
                if !roles.contains(&role) {
                    return Err(format!(
                        "vertex element has no '{axis}' property (missing x/y/z)"
                    ));
                }
            }
            Ok(roles)
        }
        "face" => {
            let mut roles = Vec::with_capacity(el.props.len());
            for p in &el.props {
                let role = match p.name.as_str() {
                    "vertex_indices" | "vertex_index" if !roles.contains(&Role::Indices) => {
                        match p.kind {
                            Kind::List { item, .. } if item.is_int() => Role::Indices,
                            Kind::List { item, .. } => {
                                return Err(format!(
                                    "face property '{}' has a non-integer index type {}",
                                    p.name,
                                    item.name()
                                ))
                            }
                            Kind::Scalar(_) => {
                                return Err(format!("face property '{}' is not a list", p.name))
                            }
                        }
                    }
                    "region" => {
                        scalar_only(p)?;
                        Role::Region
                    }
                    _ => Role::Skip,
                };
                roles.push(role);
            }
            if !roles.contains(&Role::Indices) {
                return Err("face element has no vertex_indices list".into());
            }
            Ok(roles)
        }
        _ => Ok(vec![Role::Skip; el.props.len()]),
    }
}

/// Why reading a value failed.
enum Fail {
    /// The data ended.
    Eof,
    /// The data is malformed (reason).
    Bad(String),
}

type F<T> = std::result::Result<T, Fail>;

/// A source of body values: ASCII lines or binary bytes.
trait Body {
    /// Start the next record; [`Fail::Eof`] if the data has ended.
    fn begin(&mut self) -> F<()>;
    /// Read one value of type `t`.
    fn scalar(&mut self, t: Scalar) -> F<Num>;
    /// Skip `n` values of type `t`.
    fn skip(&mut self, t: Scalar, n: u64) -> F<()>;
    /// Finish the record (ASCII: the line must have no values left).
    fn end(&mut self) -> F<()>;
    /// After the last element: only whitespace may remain.
    fn finish(&mut self) -> R<()>;
    /// Body bytes not yet consumed.
    fn remaining(&self) -> usize;
    /// Where the current record is, for messages (" (line 23)" or "").
    fn location(&self) -> String;
}

struct BinaryBody<'a> {
    bytes: &'a [u8],
    pos: usize,
    big: bool,
}

impl BinaryBody<'_> {
    fn take<const N: usize>(&mut self) -> F<[u8; N]> {
        let end = self
            .pos
            .checked_add(N)
            .filter(|&e| e <= self.bytes.len())
            .ok_or(Fail::Eof)?;
        let mut a = [0u8; N];
        a.copy_from_slice(&self.bytes[self.pos..end]);
        self.pos = end;
        Ok(a)
    }
}

macro_rules! decode {
    ($self:ident, $t:ty, $n:literal) => {{
        let a = $self.take::<$n>()?;
        if $self.big {
            <$t>::from_be_bytes(a)
        } else {
            <$t>::from_le_bytes(a)
        }
    }};
}

impl Body for BinaryBody<'_> {
    fn begin(&mut self) -> F<()> {
        if self.pos >= self.bytes.len() {
            Err(Fail::Eof)
        } else {
            Ok(())
        }
    }

    fn scalar(&mut self, t: Scalar) -> F<Num> {
        Ok(match t {
            Scalar::I8 => Num::Int(decode!(self, i8, 1).into()),
            Scalar::U8 => Num::Int(decode!(self, u8, 1).into()),
            Scalar::I16 => Num::Int(decode!(self, i16, 2).into()),
            Scalar::U16 => Num::Int(decode!(self, u16, 2).into()),
            Scalar::I32 => Num::Int(decode!(self, i32, 4).into()),
            Scalar::U32 => Num::Int(decode!(self, u32, 4).into()),
            Scalar::F32 => Num::Float(decode!(self, f32, 4).into()),
            Scalar::F64 => Num::Float(decode!(self, f64, 8)),
        })
    }

    fn skip(&mut self, t: Scalar, n: u64) -> F<()> {
        let need = u128::from(n) * t.size() as u128;
        if need > self.remaining() as u128 {
            return Err(Fail::Eof);
        }
        self.pos += need as usize;
        Ok(())
    }

    fn end(&mut self) -> F<()> {
        Ok(())
    }

    fn finish(&mut self) -> R<()> {
        let rest = &self.bytes[self.pos.min(self.bytes.len())..];
        if rest.iter().all(u8::is_ascii_whitespace) {
            Ok(())
        } else {
            Err(format!(
                "{} bytes of data after the last element: the header counts do not match the data",
                rest.len()
            ))
        }
    }

    fn remaining(&self) -> usize {
        self.bytes.len().saturating_sub(self.pos)
    }

    fn location(&self) -> String {
        String::new()
    }
}

struct AsciiBody<'a> {
    bytes: &'a [u8],
    pos: usize,
    line_no: usize,
    tokens: Vec<&'a [u8]>,
    next: usize,
}

impl<'a> AsciiBody<'a> {
    fn new(bytes: &'a [u8], header_lines: usize) -> Self {
        AsciiBody {
            bytes,
            pos: 0,
            line_no: header_lines,
            tokens: Vec::new(),
            next: 0,
        }
    }

    fn next_line(&mut self) -> Option<&'a [u8]> {
        let rest = self.bytes.get(self.pos..).filter(|r| !r.is_empty())?;
        let (line, advance) = match rest.iter().position(|&b| b == b'\n') {
            Some(i) => (&rest[..i], i + 1),
            None => (rest, rest.len()),
        };
        self.pos += advance;
        self.line_no += 1;
        Some(line)
    }

    fn token(&mut self) -> F<&'a [u8]> {
        match self.tokens.get(self.next) {
            Some(&t) => {
                self.next += 1;
                Ok(t)
            }
            None => Err(self.too_few()),
        }
    }

    /// A short line: truncation if it is the last line of the file, malformed otherwise.
    fn too_few(&self) -> Fail {
        if self.pos >= self.bytes.len() {
            Fail::Eof
        } else {
            Fail::Bad("too few values on the line".into())
        }
    }
}

/// Parse one ASCII token as a value of type `t`.
fn parse_token(tok: &[u8], t: Scalar) -> std::result::Result<Num, String> {
    let s = String::from_utf8_lossy(tok);
    let not_a_number = || format!("'{}' is not a number", show(&s));
    if t.is_int() {
        let v = match s.parse::<i64>() {
            Ok(v) => v,
            Err(_) => {
                let f: f64 = s.parse().map_err(|_| not_a_number())?;
                if f.fract() == 0.0 && f.abs() < 9.0e18 {
                    f as i64
                } else {
                    return Err(format!("'{}' is not an integer ({})", show(&s), t.name()));
                }
            }
        };
        let (lo, hi) = t.int_range();
        if v < lo || v > hi {
            return Err(format!("{v} is out of range for {}", t.name()));
        }
        Ok(Num::Int(v))
    } else {
        s.parse::<f64>().map(Num::Float).map_err(|_| not_a_number())
    }
}

impl Body for AsciiBody<'_> {
    fn begin(&mut self) -> F<()> {
        loop {
            let Some(line) = self.next_line() else {
                return Err(Fail::Eof);
            };
            self.tokens.clear();
            self.tokens.extend(
                line.split(u8::is_ascii_whitespace)
                    .filter(|t| !t.is_empty()),
            );
            self.next = 0;
            if !self.tokens.is_empty() {
                return Ok(());
            }
        }
    }

    fn scalar(&mut self, t: Scalar) -> F<Num> {
        let tok = self.token()?;
        parse_token(tok, t).map_err(Fail::Bad)
    }

    fn skip(&mut self, _t: Scalar, n: u64) -> F<()> {
        let left = (self.tokens.len() - self.next.min(self.tokens.len())) as u64;
        if n > left {
            return Err(self.too_few());
        }
        self.next += n as usize;
        Ok(())
    }

    fn end(&mut self) -> F<()> {
        let extra = self.tokens.len().saturating_sub(self.next);
        if extra > 0 {
            return Err(Fail::Bad(format!(
                "{extra} more values on the line than the header declares"
            )));
        }
        Ok(())
    }

    fn finish(&mut self) -> R<()> {
        while let Some(line) = self.next_line() {
            if !line.iter().all(u8::is_ascii_whitespace) {
                return Err(format!(
                    "data after the last element on line {}: the header counts do not match \
                     the data",
                    self.line_no
                ));
            }
        }
        Ok(())
    }

    fn remaining(&self) -> usize {
        self.bytes.len().saturating_sub(self.pos)
    }

    fn location(&self) -> String {
        format!(" (line {})", self.line_no)
    }
}

/// The values of one record that the reader keeps.
#[derive(Default)]
struct Record {
    xyz: [f64; 3],
    region: Region,
    tri: [u32; 3],
}

fn region_of(v: Num) -> std::result::Result<Region, String> {
    match v {
        Num::Int(c) => Ok(Region::from_code(c)),
        Num::Float(f) if f.is_finite() => Ok(Region::from_code(i64::from(f != 0.0))),
        Num::Float(f) => Err(format!("region label {f} is not finite")),
    }
}

fn index_of(v: Num) -> std::result::Result<u32, String> {
    match v {
        Num::Int(i) if i < 0 => Err(format!("negative vertex index {i}")),
        Num::Int(i) => u32::try_from(i).map_err(|_| format!("vertex index {i} is out of range")),
        // Index types are checked to be integers in the header.
        Num::Float(f) => Err(format!("vertex index {f} is not an integer")),
    }
}

fn list_len(v: Num) -> std::result::Result<u64, String> {
    match v {
        Num::Int(n) => u64::try_from(n).map_err(|_| format!("negative list length {n}")),
        // Count types are checked to be integers in the header.
        Num::Float(f) => Err(format!("list length {f} is not an integer")),
    }
}

/// Read one record of `el` into `rec`.
fn read_record<B: Body>(body: &mut B, el: &Element, roles: &[Role], rec: &mut Record) -> F<()> {
    body.begin()?;
    for (p, &role) in el.props.iter().zip(roles) {
        let tag = |f: Fail| match f {
            Fail::Bad(s) => Fail::Bad(format!("property '{}': {s}", show(&p.name))),
            Fail::Eof => Fail::Eof,
        };
        let bad = |s: String| tag(Fail::Bad(s));
        match (p.kind, role) {
            (Kind::Scalar(t), Role::Skip) => body.skip(t, 1).map_err(tag)?,
            (Kind::Scalar(t), role) => {
                let v = body.scalar(t).map_err(tag)?;
                match role {
                    Role::X => rec.xyz[0] = v.as_f64(),
                    Role::Y => rec.xyz[1] = v.as_f64(),
                    Role::Z => rec.xyz[2] = v.as_f64(),
                    Role::Region => rec.region = region_of(v).map_err(bad)?,
                    Role::Indices | Role::Skip => {}
                }
            }
            (Kind::List { count, item }, role) => {
                let n = list_len(body.scalar(count).map_err(tag)?).map_err(bad)?;
                if role == Role::Indices {
                    if n != 3 {
                        return Err(Fail::Bad(format!(
                            "polygon with {n} vertices; only triangles are supported \
                             (triangulate the mesh first)"
                        )));
                    }
                    for k in 0..3 {
                        rec.tri[k] = index_of(body.scalar(item).map_err(tag)?).map_err(bad)?;
                    }
                } else {
                    body.skip(item, n).map_err(tag)?;
                }
            }
        }
    }
    body.end()
}

fn read_body<B: Body>(header: &Header, roles: &[Vec<Role>], body: &mut B) -> R<Mesh> {
    let mut mesh = Mesh::default();
    for (el, roles) in header.elements.iter().zip(roles) {
        if el.props.is_empty() {
            continue; // records without properties take no data
        }
        let is_vertex = el.name == "vertex";
        let is_face = el.name == "face";
        let labelled = roles.contains(&Role::Region);
        let cap = el
            .count
            .min((body.remaining() / el.min_record_bytes(header.encoding, roles)) as u64)
            as usize;
        if is_vertex {
            mesh.positions.reserve_exact(cap);
            if labelled {
                mesh.vertex_region.reserve_exact(cap);
            }
        } else if is_face {
            mesh.faces.reserve_exact(cap);
            if labelled {
                mesh.face_region.reserve_exact(cap);
            }
        }
        let mut rec = Record::default();
        for i in 0..el.count {
            match read_record(body, el, roles, &mut rec) {
                Ok(()) => {}
                Err(Fail::Eof) => {
                    return Err(format!(
                        "truncated: expected {}, file ends after {i}",
                        el.describe()
                    ))
                }
                Err(Fail::Bad(s)) => {
                    return Err(format!("{} {i}{}: {s}", show(&el.name), body.location()))
                }
            }
            if is_vertex {
                if !rec.xyz.iter().all(|c| c.is_finite()) {
                    return Err(format!(
                        "non-finite coordinate at vertex {i}{}",
                        body.location()
                    ));
                }
                mesh.positions.push(rec.xyz);
                if labelled {
                    mesh.vertex_region.push(rec.region);
                }
            } else if is_face {
                mesh.faces.push(rec.tri);
                if labelled {
                    mesh.face_region.push(rec.region);
                }
            }
        }
    }
    body.finish()?;
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use std::path::PathBuf;

    /// The octahedron's connectivity with awkward coordinates and labels.
    fn labelled_octahedron() -> Mesh {
        use Region::{Aperture as A, Exine as E};
        Mesh {
            positions: vec![
                [0.1, 1.0 / 3.0, -0.0],
                [-1.0, 1e-300, 5e-324],
                [f64::MAX, 1.0, 2.0f64.sqrt()],
                [0.0, -1.0, std::f64::consts::PI],
                [123_456_789.123_456_79, 1e17, 1e-7],
                [-f64::MIN_POSITIVE, 0.0, -1.0],
            ],
            vertex_region: vec![E, A, E, E, A, E],
            face_region: vec![A, A, E, E, E, A, E, A],
            ..crate::mesh::sphere::octasphere(0)
        }
    }

    fn p() -> &'static Path {
        Path::new("test.ply")
    }

    fn same(a: &Mesh, b: &Mesh) {
        assert_eq!(a.positions.len(), b.positions.len());
        for (pa, pb) in a.positions.iter().zip(&b.positions) {
            assert_eq!(
                pa.map(f64::to_bits),
                pb.map(f64::to_bits),
                "{pa:?} vs {pb:?}"
            );
        }
        assert_eq!(a.faces, b.faces);
        assert_eq!(a.vertex_region, b.vertex_region);
        assert_eq!(a.face_region, b.face_region);
    }

    fn err(bytes: &[u8]) -> String {
        match read_bytes(bytes, p()) {
            Ok(m) => panic!("expected an error, got {m:?}"),
            Err(e) => {
                assert!(matches!(e, Error::Ply { .. }), "{e:?}");
                let s = e.to_string();
                assert!(s.starts_with("test.ply: "), "{s}");
                assert!(!s.contains('\n'), "{s}");
                s
            }
        }
    }

    /// A little binary body writer for hand-made test files.
    struct Bin {
        out: Vec<u8>,
        big: bool,
    }

    impl Bin {
        fn new(header: &str, big: bool) -> Self {
            Bin {
                out: header.as_bytes().to_vec(),
                big,
            }
        }
        fn put<const N: usize>(&mut self, le: [u8; N], be: [u8; N]) -> &mut Self {
            self.out.extend_from_slice(if self.big { &be } else { &le });
            self
        }
        fn f32(&mut self, v: f32) -> &mut Self {
            self.put(v.to_le_bytes(), v.to_be_bytes())
        }
        fn f64(&mut self, v: f64) -> &mut Self {
            self.put(v.to_le_bytes(), v.to_be_bytes())
        }
        fn u8(&mut self, v: u8) -> &mut Self {
            self.out.push(v);
            self
        }
        fn i16(&mut self, v: i16) -> &mut Self {
            self.put(v.to_le_bytes(), v.to_be_bytes())
        }
        fn i32(&mut self, v: i32) -> &mut Self {
            self.put(v.to_le_bytes(), v.to_be_bytes())
        }
        fn u32(&mut self, v: u32) -> &mut Self {
            self.put(v.to_le_bytes(), v.to_be_bytes())
        }
    }

    const TETRA_FACES: [[u32; 3]; 4] = [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]];

    #[test]
    fn binary_round_trip_is_bit_exact_and_deterministic() {
        let m = labelled_octahedron();
        let bytes = to_bytes(&m, PlyFormat::BinaryLittleEndian);
        assert_eq!(bytes, to_bytes(&m, PlyFormat::BinaryLittleEndian));
        let header = "ply\nformat binary_little_endian 1.0\ncomment written by pollen\n\
                      comment region 0 = exine, 1 = aperture\nelement vertex 6\n\
                      property double x\nproperty double y\nproperty double z\n\
                      property uchar region\nelement face 8\n\
                      property list uchar int vertex_indices\nproperty uchar region\nend_header\n";
        assert!(bytes.starts_with(header.as_bytes()));
        assert_eq!(bytes.len(), header.len() + 6 * 25 + 8 * 14);
        same(&read_bytes(&bytes, p()).unwrap(), &m);
    }

    #[test]
    fn ascii_round_trip_is_bit_exact() {
        let m = labelled_octahedron();
        let bytes = to_bytes(&m, PlyFormat::Ascii);
        let text = std::str::from_utf8(&bytes).unwrap();
        assert!(text.starts_with("ply\nformat ascii 1.0\n"), "{text}");
        assert!(text.contains("\n0.1 0.3333333333333333 -0.0 0\n"), "{text}");
        assert!(text.contains("\n3 0 2 4 1\n"), "{text}");
        same(&read_bytes(&bytes, p()).unwrap(), &m);
    }

    #[test]
    fn unlabelled_mesh_has_no_region_properties() {
        let mut m = labelled_octahedron();
        m.vertex_region.clear();
        m.face_region.clear();
        for format in [PlyFormat::BinaryLittleEndian, PlyFormat::Ascii] {
            let bytes = to_bytes(&m, format);
            let text = String::from_utf8_lossy(&bytes);
            assert!(!text.contains("region"), "{text}");
            let back = read_bytes(&bytes, p()).unwrap();
            same(&back, &m);
        }
        // Only face labels.
        m.face_region = labelled_octahedron().face_region;
        let back = read_bytes(&to_bytes(&m, PlyFormat::BinaryLittleEndian), p()).unwrap();
        same(&back, &m);
    }

    #[test]
    fn write_and_read_files_atomically() {
        let dir = std::env::temp_dir().join(format!("pollen-ply-test-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("octa.ply");
        let m = labelled_octahedron();
        write(&path, &m, PlyFormat::Ascii).unwrap();
        write(&path, &m, PlyFormat::BinaryLittleEndian).unwrap(); // replaces the file
        same(&read(&path).unwrap(), &m);
        assert_eq!(fs::read(&path).unwrap(), to_bytes(&m, PlyFormat::default()));
        let names: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(
            names,
            vec![OsString::from("octa.ply")],
            "temporary file left behind"
        );

        // Unwritable meshes are refused and leave the old file alone.
        let mut bad = m.clone();
        bad.positions[3][1] = f64::NAN;
        let e = write(&path, &bad, PlyFormat::Ascii)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not written") && e.contains("non-finite"), "{e}");
        let mut bad = m.clone();
        bad.faces[2][1] = 6;
        let e = write(&path, &bad, PlyFormat::Ascii)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("face 2 refers to vertex 6 but there are 6 vertices"),
            "{e}"
        );
        let mut bad = m.clone();
        bad.vertex_region.pop();
        assert!(write(&path, &bad, PlyFormat::Ascii).is_err());
        same(&read(&path).unwrap(), &m);

        // Missing file and missing directory are I/O errors naming the path.
        let missing = dir.join("nope.ply");
        let e = read(&missing).unwrap_err();
        assert!(matches!(e, Error::Io { .. }) && e.to_string().contains("nope.ply"));
        let e = write(&dir.join("no/such/dir.ply"), &m, PlyFormat::Ascii).unwrap_err();
        assert!(matches!(e, Error::Io { .. }), "{e}");
        fs::remove_dir_all(&dir).unwrap();
    }

    /// A MeshLab-style ASCII file: float coordinates, normals, colours, an int region, extra
    /// elements before and after, comments, obj_info, CRLF line ends.
    const FOREIGN_ASCII: &str = include_str!("../../tests/data/ply/tetra_foreign_ascii.ply");

    #[test]
    fn foreign_ascii_with_extra_properties_and_elements() {
        for text in [
            FOREIGN_ASCII.to_string(),
            FOREIGN_ASCII.replace('\n', "\r\n"),
        ] {
            let m = read_bytes(text.as_bytes(), p()).unwrap();
            assert_eq!(m.positions.len(), 4);
            assert_eq!(m.positions[1], [1.5, -0.25, 0.0]);
            assert_eq!(m.positions[3], [0.0, 0.0, 1e-3]);
            assert_eq!(m.faces, TETRA_FACES);
            use Region::{Aperture as A, Exine as E};
            assert_eq!(m.vertex_region, vec![E, A, A, E]);
            assert!(m.face_region.is_empty());
        }
    }

    #[test]
    fn big_endian_with_float_coords_short_region_and_normals() {
        let header = "ply\nformat binary_big_endian 1.0\nelement vertex 4\nproperty float32 x\n\
                      property float32 y\nproperty float32 z\nproperty float nx\n\
                      property float ny\nproperty float nz\nproperty int16 region\n\
                      element face 4\nproperty list int32 int32 vertex_indices\n\
                      property double region\nend_header\n";
        let mut b = Bin::new(header, true);
        let pts = [
            [0.5f32, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        for (i, q) in pts.iter().enumerate() {
            b.f32(q[0])
                .f32(q[1])
                .f32(q[2])
                .f32(0.0)
                .f32(0.0)
                .f32(1.0)
                .i16(i as i16 - 1);
        }
        for (i, f) in TETRA_FACES.iter().enumerate() {
            b.i32(3);
            for &v in f {
                b.i32(v as i32);
            }
            b.f64(if i == 2 { 0.0 } else { 2.5 });
        }
        let m = read_bytes(&b.out, p()).unwrap();
        assert_eq!(m.positions[0], [0.5, 0.0, 0.0]);
        assert_eq!(m.positions[3], [0.0, 0.0, 1.0]);
        assert_eq!(m.faces, TETRA_FACES);
        use Region::{Aperture as A, Exine as E};
        assert_eq!(m.vertex_region, vec![A, E, A, A]);
        assert_eq!(m.face_region, vec![A, A, E, A]);
    }

    /// Blender / trimesh style little-endian file: uchar (uint8) list counts, uint indices,
    /// `vertex_index`, colours with alpha, texture coordinates, an `edge` element before faces
    /// and a `material` element after them.
    #[test]
    fn little_endian_uint8_counts_uint_indices_and_extra_elements() {
        let header = "ply\r\nformat binary_little_endian 1.0\r\ncomment Created by Blender\r\n\
                      element vertex 4\r\nproperty double x\r\nproperty double y\r\n\
                      property double z\r\nproperty float s\r\nproperty float t\r\n\
                      property uchar red\r\nproperty uchar green\r\nproperty uchar blue\r\n\
                      property uchar alpha\r\nelement edge 2\r\nproperty int vertex1\r\n\
                      property int vertex2\r\nelement face 4\r\n\
                      property list uint8 uint vertex_index\r\n\
                      property list uchar float texcoord\r\nelement material 1\r\n\
                      property list ushort char name\r\nend_header\r\n";
        let mut b = Bin::new(header, false);
        for i in 0..4 {
            b.f64(i as f64).f64(-0.5).f64(1e-20);
            b.f32(0.25).f32(0.75).u8(255).u8(0).u8(10).u8(200);
        }
        b.i32(0).i32(1).i32(2).i32(3);
        for f in TETRA_FACES {
            b.u8(3).u32(f[0]).u32(f[1]).u32(f[2]);
            b.u8(6);
            for _ in 0..6 {
                b.f32(0.5);
            }
        }
        b.out.extend_from_slice(&5u16.to_le_bytes());
        b.out.extend_from_slice(b"steel");
        let m = read_bytes(&b.out, p()).unwrap();
        assert_eq!(m.positions[2], [2.0, -0.5, 1e-20]);
        assert_eq!(m.faces, TETRA_FACES);
        assert!(m.vertex_region.is_empty() && m.face_region.is_empty());
    }

    fn valid_binary() -> Vec<u8> {
        to_bytes(&labelled_octahedron(), PlyFormat::BinaryLittleEndian)
    }

    fn header_len(bytes: &[u8]) -> usize {
        let text = String::from_utf8_lossy(bytes);
        text.find("end_header\n").unwrap() + "end_header\n".len()
    }

    #[test]
    fn truncated_binary_names_the_count() {
        let bytes = valid_binary();
        let h = header_len(&bytes);
        let e = err(&bytes[..h + 2 * 25 + 7]);
        assert!(
            e.contains("truncated: expected 6 vertices, file ends after 2"),
            "{e}"
        );
        let e = err(&bytes[..h + 6 * 25 + 3 * 14 + 1]);
        assert!(
            e.contains("truncated: expected 8 faces, file ends after 3"),
            "{e}"
        );
        let e = err(&bytes[..h]);
        assert!(e.contains("file ends after 0"), "{e}");
        // Truncated ASCII, in the middle of a line and between lines.
        let text = to_bytes(&labelled_octahedron(), PlyFormat::Ascii);
        let e = err(&text[..text.len() - 4]);
        assert!(
            e.contains("truncated: expected 8 faces, file ends after 7"),
            "{e}"
        );
        let e = err(&text[..text.len() - 10]);
        assert!(
            e.contains("truncated: expected 8 faces, file ends after 7"),
            "{e}"
        );
        let e = err(&text[..text.len() - 12]);
        assert!(
            e.contains("truncated: expected 8 faces, file ends after 6"),
            "{e}"
        );
    }

    #[test]
    fn garbage_is_not_a_ply_file() {
        let mut rng = Rng::new(3);
        let junk: Vec<u8> = (0..1000).map(|_| rng.next_u64() as u8).collect();
        assert!(err(&junk).contains("not a PLY file"));
        assert!(err(b"").contains("not a PLY file"));
        assert!(err(b"plyx\nformat ascii 1.0\nend_header\n").contains("not a PLY file"));
        let mut after_magic = b"ply\n".to_vec();
        after_magic.extend_from_slice(&junk);
        let e = err(&after_magic);
        assert!(
            e.contains("not text") || e.contains("unknown header keyword"),
            "{e}"
        );
    }

    #[test]
    fn header_errors() {
        let v = "element vertex 0\nproperty float x\nproperty float y\nproperty float z\n";
        let cases: Vec<(String, &str)> = vec![
            (
                format!("ply\nformat binary_middle_endian 1.0\n{v}end_header\n"),
                "unknown format 'binary_middle_endian'",
            ),
            (
                format!("ply\nformat ascii 1.0\n{v}"),
                "header has no end_header",
            ),
            (
                "ply\nformat ascii 1.0\nelement vertex 12a\nend_header\n".into(),
                "vertex count is not a number: '12a'",
            ),
            (
                "ply\nformat ascii 1.0\nelement vertex -3\nend_header\n".into(),
                "vertex count is negative",
            ),
            (
                "ply\nformat ascii 1.0\nelement vertex 99999999999\nend_header\n".into(),
                "exceeds the supported maximum",
            ),
            (format!("ply\n{v}end_header\n"), "header has no format line"),
            (
                "ply\nformat ascii 1.0\nend_header\n".into(),
                "no vertex element",
            ),
            (
                "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float z\n\
              end_header\n0 0\n"
                    .into(),
                "missing x/y/z",
            ),
            (
                format!("ply\nformat ascii 1.0\n{v}property quad w\nend_header\n"),
                "unknown property type 'quad'",
            ),
            (
                format!("ply\nformat ascii 1.0\n{v}property float x\nend_header\n"),
                "two properties named 'x'",
            ),
            (
                "ply\nformat ascii 1.0\nproperty float x\nend_header\n".into(),
                "property before any element",
            ),
            (
                format!("ply\nformat ascii 1.0\n{v}elemnt face 0\nend_header\n"),
                "unknown header keyword 'elemnt'",
            ),
            (
                format!(
                    "ply\nformat ascii 1.0\n{v}element face 0\nproperty int vertex_indices\n\
                      end_header\n"
                ),
                "is not a list",
            ),
            (
                format!(
                    "ply\nformat ascii 1.0\n{v}element face 0\n\
                      property list float int vertex_indices\nend_header\n"
                ),
                "non-integer count type",
            ),
            (
                format!(
                    "ply\nformat ascii 1.0\n{v}element face 0\n\
                      property list uchar float vertex_indices\nend_header\n"
                ),
                "non-integer index type",
            ),
            (
                format!(
                    "ply\nformat ascii 1.0\n{v}element face 0\nproperty uchar region\n\
                      end_header\n"
                ),
                "no vertex_indices",
            ),
            (
                format!("ply\nformat ascii 1.0\n{v}{v}end_header\n"),
                "two 'vertex' elements",
            ),
            (
                format!(
                    "ply\nformat ascii 1.0\n{v}property list uchar int x2\nproperty list \
                      uchar\nend_header\n"
                ),
                "malformed property line",
            ),
        ];
        for (text, want) in cases {
            let e = err(text.as_bytes());
            assert!(e.contains(want), "{e:?} should contain {want:?}");
        }
    }

    #[test]
    fn wrong_counts_are_detected() {
        let m = labelled_octahedron();
        let bytes = valid_binary();
        // Too many faces declared: truncated.
        let s = String::from_utf8_lossy(&bytes).replacen("element face 8", "element face 9", 1);
        let mut more = bytes.clone();
        more[..header_len(&bytes)].copy_from_slice(&s.as_bytes()[..header_len(&bytes)]);
        assert!(err(&more).contains("truncated: expected 9 faces, file ends after 8"));
        // Too few faces declared: data left over.
        let mut fewer = bytes.clone();
        fewer[..header_len(&bytes)].copy_from_slice(
            &String::from_utf8_lossy(&bytes)
                .replacen("element face 8", "element face 7", 1)
                .as_bytes()[..header_len(&bytes)],
        );
        assert!(err(&fewer).contains("14 bytes of data after the last element"));
        // ASCII: too few vertices declared, so a vertex line is read as a face.
        let text = String::from_utf8(to_bytes(&m, PlyFormat::Ascii)).unwrap();
        let e = err(text
            .replacen("element vertex 6", "element vertex 5", 1)
            .as_bytes());
        assert!(e.contains("face 0 (line 19)"), "{e}");
        // ASCII: too few faces declared.
        let e = err(text
            .replacen("element face 8", "element face 7", 1)
            .as_bytes());
        assert!(e.contains("data after the last element on line 27"), "{e}");
        // ASCII: a line with more values than declared.
        let e = err(text
            .replacen("\n3 0 2 4 1\n", "\n3 0 2 4 1 7\n", 1)
            .as_bytes());
        assert!(e.contains("face 0 (line 20): 1 more values"), "{e}");
        // Trailing whitespace is fine.
        let mut ws = bytes.clone();
        ws.extend_from_slice(b"\n");
        assert!(read_bytes(&ws, p()).is_ok());
        assert!(read_bytes(format!("{text}\n\n  \n").as_bytes(), p()).is_ok());
    }

    #[test]
    fn out_of_range_and_negative_indices() {
        let mut m = labelled_octahedron();
        m.faces[5][2] = 9000;
        for format in [PlyFormat::BinaryLittleEndian, PlyFormat::Ascii] {
            let e = err(&to_bytes(&m, format));
            assert!(
                e.contains("face 5 refers to vertex 9000 but there are 6 vertices"),
                "{e}"
            );
        }
        let text = String::from_utf8(to_bytes(&labelled_octahedron(), PlyFormat::Ascii)).unwrap();
        let e = err(text
            .replacen("\n3 0 2 4 1\n", "\n3 0 -2 4 1\n", 1)
            .as_bytes());
        assert!(e.contains("face 0 (line 20): property 'vertex_indices': negative vertex index -2"));
        let e = err(text
            .replacen("\n3 0 2 4 1\n", "\n3 0 2 4 300\n", 1)
            .as_bytes());
        assert!(e.contains("300 is out of range for uchar"), "{e}");
        let e = err(text
            .replacen("\n3 0 2 4 1\n", "\n3 0 2 x 1\n", 1)
            .as_bytes());
        assert!(e.contains("'x' is not a number"), "{e}");
    }

    #[test]
    fn polygons_are_rejected() {
        let text = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
                    property float z\nelement face 1\nproperty list uchar int vertex_indices\n\
                    end_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
        let e = err(text.as_bytes());
        assert!(
            e.contains("face 0 (line 14): polygon with 4 vertices; only triangles"),
            "{e}"
        );
        let e = err(text.replace("4 0 1 2 3", "2 0 1").as_bytes());
        assert!(e.contains("polygon with 2 vertices"), "{e}");
    }

    #[test]
    fn non_finite_values_are_rejected() {
        let text = String::from_utf8(to_bytes(&labelled_octahedron(), PlyFormat::Ascii)).unwrap();
        let e = err(text.replacen("\n0.0 -1.0 ", "\nNaN -1.0 ", 1).as_bytes());
        assert!(
            e.contains("non-finite coordinate at vertex 3 (line 17)"),
            "{e}"
        );
        let e = err(text.replacen("\n0.0 -1.0 ", "\n0.0 inf ", 1).as_bytes());
        assert!(e.contains("non-finite coordinate at vertex 3"), "{e}");
        let mut m = labelled_octahedron();
        m.positions[5][2] = f64::NEG_INFINITY;
        let e = err(&to_bytes(&m, PlyFormat::BinaryLittleEndian));
        assert!(e.contains("non-finite coordinate at vertex 5"), "{e}");
    }

    #[test]
    fn integral_floats_are_accepted_for_integer_properties() {
        let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty int x\nproperty int y\n\
                    property int z\nproperty uint8 region\nelement face 1\n\
                    property list uchar int vertex_indices\nend_header\n\
                    0 0 0 0.0\n1 0 0 1.0\n0 1 0 2\n3.0 0 1 2\n";
        let m = read_bytes(text.as_bytes(), p()).unwrap();
        assert_eq!(m.positions[1], [1.0, 0.0, 0.0]);
        assert_eq!(m.faces, vec![[0, 1, 2]]);
        assert_eq!(m.vertex_region[2], Region::Aperture);
        let e = err(text.replace("1.0\n", "0.5\n").as_bytes());
        assert!(e.contains("vertex 1 (line 12): property 'region': '0.5' is not an integer"));
    }

    #[test]
    fn face_element_may_precede_vertices() {
        let text =
            "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar uint vertex_indices\n\
                    element vertex 3\nproperty double x\nproperty double y\nproperty double z\n\
                    end_header\n3 2 1 0\n0 0 0\n1 0 0\n0 1 0\n";
        let m = read_bytes(text.as_bytes(), p()).unwrap();
        assert_eq!(m.faces, vec![[2, 1, 0]]);
        assert_eq!(m.positions.len(), 3);
        let e = err(text.replace("3 2 1 0", "3 3 1 0").as_bytes());
        assert!(
            e.contains("face 0 refers to vertex 3 but there are 3 vertices"),
            "{e}"
        );
    }

    #[test]
    fn huge_declared_counts_do_not_allocate() {
        // Counts far beyond the data fail fast as truncation, without huge allocations.
        let text = "ply\nformat binary_little_endian 1.0\nelement vertex 4294967295\n\
                    property double x\nproperty double y\nproperty double z\n\
                    element face 18446744073709551615\nproperty list uint uint vertex_indices\n\
                    end_header\n";
        let mut b = Bin::new(text, false);
        b.f64(1.0).f64(2.0);
        assert!(err(&b.out).contains("truncated: expected 4294967295 vertices, file ends after 0"));
        // Huge element without properties takes no data; a huge list length is truncation.
        let text = "ply\nformat binary_little_endian 1.0\nelement nothing 18446744073709551615\n\
                    element vertex 0\nproperty double x\nproperty double y\nproperty double z\n\
                    element blob 1\nproperty list uint double data\nend_header\n";
        let mut b = Bin::new(text, false);
        b.u32(u32::MAX).f64(1.0);
        assert!(err(&b.out).contains("truncated: expected 1 'blob' elements, file ends after 0"));
        let mut b = Bin::new(&text.replace("uint double", "int double"), false);
        b.i32(-1);
        assert!(err(&b.out).contains("negative list length -1"));
    }

    #[test]
    fn corrupted_files_never_panic() {
        let mut rng = Rng::new(20240611);
        let mut sources = vec![
            valid_binary(),
            to_bytes(&labelled_octahedron(), PlyFormat::Ascii),
            FOREIGN_ASCII.as_bytes().to_vec(),
        ];
        let mut be = Bin::new(
            "ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty float x\n\
             property float y\nproperty float z\nelement face 1\n\
             property list uchar uint vertex_indices\nend_header\n",
            true,
        );
        for i in 0..9 {
            be.f32(i as f32);
        }
        be.u8(3).u32(0).u32(1).u32(2);
        sources.push(be.out);
        let digits = b"0123456789";
        let mut oks = 0;
        for round in 0..3000 {
            let src = &sources[round % sources.len()];
            let mut bytes = src.clone();
            let h = header_len(src);
            let pick = |rng: &mut Rng, n: usize| (rng.next_u64() % n as u64) as usize;
            match round % 5 {
                0 => bytes.truncate(pick(&mut rng, src.len() + 1)),
                1 => {
                    for _ in 0..1 + pick(&mut rng, 4) {
                        let i = pick(&mut rng, bytes.len());
                        bytes[i] = rng.next_u64() as u8;
                    }
                }
                2 => {
                    // Corrupt the header only, favouring digits (counts) and keywords.
                    let i = pick(&mut rng, h);
                    bytes[i] = if rng.uniform() < 0.5 {
                        digits[pick(&mut rng, 10)]
                    } else {
                        rng.next_u64() as u8
                    };
                }
                3 => {
                    let i = pick(&mut rng, bytes.len());
                    let n = pick(&mut rng, 16);
                    let junk: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
                    bytes.splice(i..i, junk);
                }
                _ => {
                    let i = pick(&mut rng, bytes.len());
                    let j = i + pick(&mut rng, bytes.len() - i);
                    bytes.drain(i..j);
                }
            }
            match read_bytes(&bytes, p()) {
                Ok(_) => oks += 1,
                Err(e) => {
                    let s = e.to_string();
                    assert!(!s.contains('\n'), "multi-line error {s:?}");
                }
            }
        }
        assert!(oks < 3000, "corruption was never detected");
    }

    #[test]
    fn fixture_path_exists() {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data/ply/tetra_foreign_ascii.ply");
        let m = read(&path).unwrap();
        assert_eq!(m.faces.len(), 4);
    }
}
