//! VTK export of a run directory, for scrubbing through a pathway in ParaView: every saved
//! shape `shapes/<direction>_<dv>.ply` gets a VTK XML PolyData file `shapes/<direction>_<dv>.vtp`,
//! the rest shape `rest.vtp`, and the directory a collection `pathway.pvd` with one data set per
//! volume, `timestep` = Delta V/V0 (the rest shape at 0 unless a shape was saved there; where
//! both sweeps saved a volume, the pathway's shape).
//!
//! Each `.vtp` holds the shape's points and triangles and
//! - point data `region` (UInt8: 0 exine, 1 aperture, as in the PLY files) and
//!   `mean_curvature` (Float64, H R0: the cotangent-formula curvature of the shape analysis),
//! - cell data `region` (UInt8, the face label) and `strain` (Float64: the mean of the face's
//!   three edge strains (l - l0)/l0) and `strain_extreme` (Float64: the strain of the face's
//!   edge with the largest |(l - l0)/l0|, which keeps the sign of the worst edge).
//!
//! The files are ASCII with numbers in shortest round-trip form, so they are deterministic and
//! diff-able. Why not the vtkio crate: it has no writer for `.pvd` collections (needed anyway),
//! its last release (0.6.3) is from 2021 with 0.7 stuck at a release candidate, and as a test
//! dependency it pulled in nom 3 and quick-xml 0.22, which cargo flags as code a future Rust
//! will reject, plus minutes of build time on this machine; the two file kinds are ~100 lines of
//! XML here. The tests read the files back with a small strict reader of this XML subset
//! (tags must nest, arrays must hold the declared number of finite values).

use crate::error::{Error, Result};
use crate::mesh::{Mesh, Region, Topology};
use crate::render::run_data::{RunData, SavedShape};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What [`export_dir`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct VtkExport {
    /// The `.vtp` files (rest first, then the shapes by volume).
    pub shapes: Vec<PathBuf>,
    /// The collection file.
    pub pvd: PathBuf,
    /// `(timestep, file relative to the run directory)` of the collection, by volume.
    pub timesteps: Vec<(f64, String)>,
}

/// Per-vertex and per-face data of one shape, in the mesh's vertex and face order.
#[derive(Clone, Debug, PartialEq)]
pub struct ShapeFields {
    /// H R0 per vertex.
    pub mean_curvature: Vec<f64>,
    /// Mean edge strain per face.
    pub strain: Vec<f64>,
    /// Strain of the face's edge with the largest magnitude.
    pub strain_extreme: Vec<f64>,
}

/// Per-face mean and extreme of the per-edge `edge_strain` (edge order of `topo`).
pub fn face_strains(
    topo: &Topology,
    n_faces: usize,
    edge_strain: &[f64],
) -> Result<(Vec<f64>, Vec<f64>)> {
    if edge_strain.len() != topo.edges.len() {
        return Err(Error::Mismatch(format!(
            "{} edge strains for {} edges",
            edge_strain.len(),
            topo.edges.len()
        )));
    }
    let mut sum = vec![0.0; n_faces];
    let mut count = vec![0u32; n_faces];
    let mut extreme = vec![0.0f64; n_faces];
    for (h, &e) in topo.hinges.iter().zip(edge_strain) {
        for &f in &h.faces {
            let f = f as usize;
            if f >= n_faces {
                return Err(Error::Mismatch(format!(
                    "topology refers to face {f}, the mesh has {n_faces}"
                )));
            }
            sum[f] += e;
            count[f] += 1;
            if e.abs() > extreme[f].abs() {
                extreme[f] = e;
            }
        }
    }
    let mean = sum
        .iter()
        .zip(&count)
        .map(|(&s, &c)| if c > 0 { s / f64::from(c) } else { 0.0 })
        .collect();
    Ok((mean, extreme))
}

fn region_code(r: Region) -> u8 {
    match r {
        Region::Exine => 0,
        Region::Aperture => 1,
    }
}

/// Append a `<DataArray>` of `values` (one per line group of 9) to `out`.
fn data_array<T: std::fmt::Debug>(
    out: &mut String,
    ty: &str,
    name: &str,
    comps: usize,
    values: &[T],
) {
    let name_attr = if name.is_empty() {
        String::new()
    } else {
        format!(" Name=\"{name}\"")
    };
    let comps_attr = if comps > 1 {
        format!(" NumberOfComponents=\"{comps}\"")
    } else {
        String::new()
    };
    let _ = writeln!(
        out,
        "        <DataArray type=\"{ty}\"{name_attr}{comps_attr} format=\"ascii\">"
    );
    for chunk in values.chunks(9) {
        out.push_str("          ");
        for (i, v) in chunk.iter().enumerate() {
            if i > 0 {
                out.push(' ');
            }
            let _ = write!(out, "{v:?}");
        }
        out.push('\n');
    }
    out.push_str("        </DataArray>\n");
}

/// The `.vtp` text of `mesh` (its positions, faces and labels) with `fields`. Errors if a field
/// has the wrong length or a value is not finite.
pub fn polydata_xml(mesh: &Mesh, fields: &ShapeFields) -> Result<String> {
    let (nv, nf) = (mesh.positions.len(), mesh.faces.len());
    let checks = [
        ("mean_curvature", fields.mean_curvature.len(), nv),
        ("strain", fields.strain.len(), nf),
        ("strain_extreme", fields.strain_extreme.len(), nf),
        ("vertex regions", mesh.vertex_region.len(), nv),
        ("face regions", mesh.face_region.len(), nf),
    ];
    for (what, got, want) in checks {
        if got != want {
            return Err(Error::Mismatch(format!(
                "VTK export: {got} {what} for {want}"
            )));
        }
    }
    let finite = mesh.positions.iter().flatten().all(|v| v.is_finite())
        && [
            &fields.mean_curvature,
            &fields.strain,
            &fields.strain_extreme,
        ]
        .iter()
        .all(|f| f.iter().all(|v| v.is_finite()));
    if !finite {
        return Err(Error::Numerical(
            "VTK export: refusing to write a NaN or infinite value".into(),
        ));
    }
    let mut out = String::with_capacity(64 * (nv + nf));
    out.push_str("<?xml version=\"1.0\"?>\n");
    out.push_str("<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n");
    out.push_str("  <PolyData>\n");
    let _ = writeln!(
        out,
        "    <Piece NumberOfPoints=\"{nv}\" NumberOfVerts=\"0\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"{nf}\">"
    );
    out.push_str("      <PointData Scalars=\"mean_curvature\">\n");
    let vr: Vec<u8> = mesh.vertex_region.iter().map(|&r| region_code(r)).collect();
    data_array(&mut out, "UInt8", "region", 1, &vr);
    data_array(
        &mut out,
        "Float64",
        "mean_curvature",
        1,
        &fields.mean_curvature,
    );
    out.push_str("      </PointData>\n");
    out.push_str("      <CellData Scalars=\"strain\">\n");
    let fr: Vec<u8> = mesh.face_region.iter().map(|&r| region_code(r)).collect();
    data_array(&mut out, "UInt8", "region", 1, &fr);
    data_array(&mut out, "Float64", "strain", 1, &fields.strain);
    data_array(
        &mut out,
        "Float64",
        "strain_extreme",
        1,
        &fields.strain_extreme,
    );
    out.push_str("      </CellData>\n");
    out.push_str("      <Points>\n");
    let flat: Vec<f64> = mesh.positions.iter().flatten().copied().collect();
    data_array(&mut out, "Float64", "", 3, &flat);
    out.push_str("      </Points>\n");
    out.push_str("      <Polys>\n");
    let conn: Vec<u32> = mesh.faces.iter().flatten().copied().collect();
    data_array(&mut out, "Int64", "connectivity", 1, &conn);
    let offsets: Vec<u64> = (1..=nf as u64).map(|k| 3 * k).collect();
    data_array(&mut out, "Int64", "offsets", 1, &offsets);
    out.push_str("      </Polys>\n");
    out.push_str("    </Piece>\n  </PolyData>\n</VTKFile>\n");
    Ok(out)
}

/// The `.pvd` text of a collection: `(timestep, file)` in the order given.
pub fn collection_xml(entries: &[(f64, String)]) -> Result<String> {
    let mut out = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
    );
    for (t, file) in entries {
        if !t.is_finite() {
            return Err(Error::Numerical(format!("VTK collection: timestep {t}")));
        }
        let _ = writeln!(
            out,
            "    <DataSet timestep=\"{t:?}\" group=\"\" part=\"0\" file=\"{}\"/>",
            xml_escape(file)
        );
    }
    out.push_str("  </Collection>\n</VTKFile>\n");
    Ok(out)
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('"', "&quot;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The fields of one shape of a run: curvature and edge strains from the shape analysis.
fn fields(
    analyzer: &crate::analysis::Analyzer,
    topo: &Topology,
    shape: &Mesh,
) -> Result<ShapeFields> {
    let d = analyzer.describe(&shape.positions)?;
    let (strain, strain_extreme) = face_strains(topo, shape.faces.len(), &d.strain.values)?;
    Ok(ShapeFields {
        mean_curvature: d.curvature.h_r0,
        strain,
        strain_extreme,
    })
}

/// (Re)write `rest.vtp`, `shapes/*.vtp` and `pathway.pvd` of the run directory `dir` from its
/// run.json, pathway.csv, rest.ply and saved shapes.
pub fn export_dir(dir: &Path) -> Result<VtkExport> {
    let run = RunData::read(dir)?;
    let (rest, topo, analyzer) = run.analyzer()?;
    let write = |path: &Path, text: &str| crate::rundir::write_atomic(path, text.as_bytes());
    let rest_path = dir.join("rest.vtp");
    write(
        &rest_path,
        &polydata_xml(&rest, &fields(&analyzer, &topo, &rest)?)?,
    )?;
    let saved: Vec<SavedShape> = run.saved_shapes()?;
    let mut shapes = vec![rest_path];
    let mut timesteps = Vec::new();
    if !saved.iter().any(|s| s.dv.abs() < 1e-9) {
        timesteps.push((0.0, "rest.vtp".to_string()));
    }
    // Every saved shape file (both sweeps), and the collection over one per volume.
    let shapes_dir = dir.join("shapes");
    let mut all: Vec<PathBuf> = Vec::new();
    if shapes_dir.is_dir() {
        for e in std::fs::read_dir(&shapes_dir).map_err(|e| Error::io(&shapes_dir, e))? {
            let p = e.map_err(|e| Error::io(&shapes_dir, e))?.path();
            if p.extension().is_some_and(|x| x == "ply") {
                all.push(p);
            }
        }
    }
    all.sort();
    for p in &all {
        let mut shape = crate::mesh::ply::read(p)?;
        if shape.positions.len() != rest.positions.len() || shape.faces != rest.faces {
            return Err(Error::Mismatch(format!(
                "{}: not the topology of the rest mesh",
                p.display()
            )));
        }
        shape.vertex_region.clone_from(&rest.vertex_region);
        shape.face_region.clone_from(&rest.face_region);
        let out = p.with_extension("vtp");
        write(
            &out,
            &polydata_xml(&shape, &fields(&analyzer, &topo, &shape)?)?,
        )?;
        shapes.push(out);
    }
    for s in &saved {
        let name = s
            .path
            .with_extension("vtp")
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        timesteps.push((s.dv, format!("shapes/{name}")));
    }
    let pvd = dir.join("pathway.pvd");
    write(&pvd, &collection_xml(&timesteps)?)?;
    Ok(VtkExport {
        shapes,
        pvd,
        timesteps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One element of a parsed file: its tag, attributes and text (trimmed).
    #[derive(Debug)]
    struct Element {
        tag: String,
        attrs: Vec<(String, String)>,
        text: String,
    }

    impl Element {
        fn attr(&self, k: &str) -> Option<&str> {
            self.attrs
                .iter()
                .find(|(a, _)| a == k)
                .map(|(_, v)| v.as_str())
        }
    }

    /// Parse the XML subset the exporter writes, strictly: a declaration, then elements with
    /// quoted attributes, properly nested and closed. Returns the elements in document order
    /// with the path of their ancestors' tags.
    fn parse(xml: &str) -> Vec<(Vec<String>, Element)> {
        let body = xml
            .strip_prefix("<?xml version=\"1.0\"?>\n")
            .expect("XML declaration");
        let mut stack: Vec<(String, usize)> = Vec::new();
        let mut out: Vec<(Vec<String>, Element)> = Vec::new();
        let mut rest = body;
        while let Some(open) = rest.find('<') {
            let text = &rest[..open];
            if let Some((_, k)) = stack.last() {
                out[*k].1.text.push_str(text.trim());
            } else {
                assert!(text.trim().is_empty(), "text outside the root: {text}");
            }
            let close = rest[open..].find('>').expect("unclosed tag") + open;
            let inner = &rest[open + 1..close];
            rest = &rest[close + 1..];
            if let Some(name) = inner.strip_prefix('/') {
                let (top, _) = stack.pop().expect("closing tag without an opening one");
                assert_eq!(top, name, "tags must nest");
                continue;
            }
            let empty = inner.ends_with('/');
            let inner = inner.trim_end_matches('/');
            let mut parts = inner.splitn(2, char::is_whitespace);
            let tag = parts.next().expect("tag name").to_string();
            let mut attrs = Vec::new();
            let mut a = parts.next().unwrap_or("").trim();
            while !a.is_empty() {
                let eq = a.find("=\"").expect("attribute");
                let key = a[..eq].trim().to_string();
                let end = a[eq + 2..].find('"').expect("quoted value") + eq + 2;
                attrs.push((key, a[eq + 2..end].to_string()));
                a = a[end + 1..].trim();
            }
            let path: Vec<String> = stack.iter().map(|(t, _)| t.clone()).collect();
            out.push((
                path,
                Element {
                    tag: tag.clone(),
                    attrs,
                    text: String::new(),
                },
            ));
            if !empty {
                stack.push((tag, out.len() - 1));
            }
        }
        assert!(stack.is_empty(), "unclosed elements: {stack:?}");
        assert!(rest.trim().is_empty());
        out
    }

    /// The values of a DataArray, parsed as f64 (all must be finite).
    fn values(e: &Element) -> Vec<f64> {
        e.text
            .split_whitespace()
            .map(|v| {
                let x: f64 = v.parse().unwrap_or_else(|_| panic!("not a number: {v}"));
                assert!(x.is_finite(), "{v}");
                x
            })
            .collect()
    }

    /// The arrays under `section` (e.g. "PointData"): (name, number of values).
    fn arrays(doc: &[(Vec<String>, Element)], section: &str) -> Vec<(String, usize)> {
        doc.iter()
            .filter(|(p, e)| e.tag == "DataArray" && p.last().map(String::as_str) == Some(section))
            .map(|(_, e)| (e.attr("Name").unwrap_or("").to_string(), values(e).len()))
            .collect()
    }

    /// A fixture run directory copied to a fresh temporary directory.
    fn run_copy(name: &str) -> PathBuf {
        let src = crate::render::fixtures::fixture("tricolpate", "g10000_f0.01");
        let dst = crate::render::pathway_figs::tests::temp_dir(name).join("run");
        std::fs::create_dir_all(dst.join("shapes")).expect("dir");
        for f in ["run.json", "pathway.csv", "rest.ply"] {
            std::fs::copy(src.join(f), dst.join(f)).expect("copy");
        }
        for e in std::fs::read_dir(src.join("shapes")).expect("shapes") {
            let p = e.expect("entry").path();
            std::fs::copy(&p, dst.join("shapes").join(p.file_name().expect("name"))).expect("copy");
        }
        dst
    }

    #[test]
    fn exported_files_parse_back_with_the_right_sizes() {
        let dir = run_copy("vtk");
        let e = export_dir(&dir).expect("export");
        let rest = crate::mesh::ply::read(&dir.join("rest.ply")).expect("rest");
        let (nv, nf) = (rest.positions.len(), rest.faces.len());
        // rest.vtp and the two saved shapes; the collection starts at the rest shape.
        assert_eq!(e.shapes.len(), 3);
        let steps: Vec<f64> = e.timesteps.iter().map(|t| t.0).collect();
        assert_eq!(steps, vec![0.0, 0.15, 0.35]);
        for path in &e.shapes {
            let doc = parse(&std::fs::read_to_string(path).expect("vtp"));
            let root = &doc[0].1;
            assert_eq!(
                (root.tag.as_str(), root.attr("type")),
                ("VTKFile", Some("PolyData"))
            );
            let piece = doc.iter().find(|(_, e)| e.tag == "Piece").expect("piece");
            assert_eq!(
                piece.1.attr("NumberOfPoints"),
                Some(nv.to_string().as_str())
            );
            assert_eq!(piece.1.attr("NumberOfPolys"), Some(nf.to_string().as_str()));
            assert_eq!(
                arrays(&doc, "PointData"),
                vec![("region".into(), nv), ("mean_curvature".into(), nv)]
            );
            assert_eq!(
                arrays(&doc, "CellData"),
                vec![
                    ("region".into(), nf),
                    ("strain".into(), nf),
                    ("strain_extreme".into(), nf)
                ]
            );
            assert_eq!(arrays(&doc, "Points"), vec![("".into(), 3 * nv)]);
            assert_eq!(
                arrays(&doc, "Polys"),
                vec![("connectivity".into(), 3 * nf), ("offsets".into(), nf)]
            );
        }
        // The points of the last shape are its PLY's, to the bit (shortest round-trip text),
        // and its strains match the shape analysis.
        let doc = parse(&std::fs::read_to_string(&e.shapes[2]).expect("vtp"));
        let points = doc
            .iter()
            .find(|(p, e)| e.tag == "DataArray" && p.last().map(String::as_str) == Some("Points"))
            .expect("points");
        let ply = crate::mesh::ply::read(&dir.join("shapes/forward_0.35.ply")).expect("ply");
        let flat: Vec<f64> = ply.positions.iter().flatten().copied().collect();
        assert_eq!(values(&points.1), flat);
        let strain = doc
            .iter()
            .find(|(_, e)| e.attr("Name") == Some("strain_extreme"))
            .map(|(_, e)| values(e))
            .expect("strain");
        let run = RunData::read(&dir).expect("run");
        let saved = run.saved_shapes().expect("saved");
        let d = &run.shapes(&saved[1..]).expect("shape")[0]
            .descriptors
            .strain;
        let lo = strain.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = strain.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert_eq!((lo, hi), (d.min.strain, d.max.strain));
        // The collection names files that exist, and exporting again gives the same bytes.
        let pvd = parse(&std::fs::read_to_string(&e.pvd).expect("pvd"));
        let sets: Vec<(f64, String)> = pvd
            .iter()
            .filter(|(_, e)| e.tag == "DataSet")
            .map(|(_, e)| {
                let t: f64 = e
                    .attr("timestep")
                    .expect("timestep")
                    .parse()
                    .expect("number");
                (t, e.attr("file").expect("file").to_string())
            })
            .collect();
        assert_eq!(sets, e.timesteps);
        assert!(sets.iter().all(|(_, f)| dir.join(f).is_file()));
        let before = std::fs::read(&e.shapes[1]).expect("vtp");
        export_dir(&dir).expect("again");
        assert_eq!(std::fs::read(&e.shapes[1]).expect("vtp"), before);
        std::fs::remove_dir_all(dir.parent().expect("parent")).ok();
    }

    #[test]
    #[should_panic(expected = "tags must nest")]
    fn the_reader_rejects_bad_nesting() {
        parse("<?xml version=\"1.0\"?>\n<a><b></a></b>\n");
    }

    #[test]
    fn face_strains_and_bad_input() {
        // A tetrahedron: 4 faces, 6 edges, each face has 3 edges.
        let mesh = Mesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
            ],
            faces: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
            vertex_region: vec![Region::Exine; 4],
            face_region: vec![Region::Exine; 4],
        };
        let topo = Topology::new(&mesh).expect("topology");
        let strain: Vec<f64> = (0..6).map(|k| f64::from(k) - 3.0).collect();
        let (mean, extreme) = face_strains(&topo, 4, &strain).expect("faces");
        for f in 0..4u32 {
            let mine: Vec<f64> = topo
                .hinges
                .iter()
                .zip(&strain)
                .filter(|(h, _)| h.faces.contains(&f))
                .map(|(_, &s)| s)
                .collect();
            assert_eq!(mine.len(), 3);
            let f = f as usize;
            assert!((mean[f] - mine.iter().sum::<f64>() / 3.0).abs() < 1e-15);
            let worst = mine
                .iter()
                .copied()
                .fold(0.0f64, |a, b| if b.abs() > a.abs() { b } else { a });
            assert_eq!(extreme[f], worst);
        }
        assert!(face_strains(&topo, 4, &strain[..5]).is_err());
        let fields = ShapeFields {
            mean_curvature: vec![0.0; 4],
            strain: vec![0.0; 4],
            strain_extreme: vec![f64::NAN; 4],
        };
        assert!(polydata_xml(&mesh, &fields).is_err(), "NaN refused");
        let short = ShapeFields {
            mean_curvature: vec![0.0; 3],
            ..fields
        };
        assert!(polydata_xml(&mesh, &short).is_err(), "wrong length refused");
        assert!(collection_xml(&[(f64::INFINITY, "a.vtp".into())]).is_err());
        assert!(export_dir(Path::new("/nonexistent/run")).is_err());
    }
}
