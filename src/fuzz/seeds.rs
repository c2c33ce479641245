//! Starting inputs for each fuzz target, built from the repository's `data/`.
//!
//! Each seed is small (a few KB at most), since a fuzzer's speed falls with input
//! length and its mutations spread over every byte: the small real files are
//! used whole, the large ones cut to their first few strands with their counts
//! rewritten to match (so the cut file is valid), and formats with no small real
//! file (HAIR with each optional array, usdz, OBJ, pbrt, Mitsuba, segment files,
//! scenes, meshes) get files made here. `hairbench fuzz-corpus` writes them as
//! the `cargo fuzz` corpus; the in-tree fuzz test starts from them directly.

use super::Target;
use crate::ingest::format::{Codec, RadiusSpec, SegmentFileWriter, WriterOptions};
use crate::ingest::hairgen::HairParams;
use crate::ingest::import::{self, HairFormat, ImportError, Strand};
use glam::Vec3;
use std::io;
use std::path::Path;

/// The seeds of `target`, reading real files from `data` (the repository's `data/`).
pub fn seeds(target: Target, data: &Path) -> io::Result<Vec<Vec<u8>>> {
    let read = |rel: &str| std::fs::read(data.join(rel));
    Ok(match target {
        Target::Import(HairFormat::TressFxAscii) => {
            vec![ascii_prefix(&read("tressfx_ascii/ruby_short_hair_16_guide.tfx")?, 3)?]
        }
        Target::Import(HairFormat::TressFx3) => vec![
            tressfx_prefix(&read("tressfx/ponytail_tail_v3.tfx")?, 144, 3, 4)?,
            tressfx_prefix(&read("tressfx/TestHair1_v3.tfx")?, 144, 3, 2)?,
        ],
        Target::Import(HairFormat::TressFx4) => vec![
            tressfx_prefix(&read("tressfx/sintel_hair_v4.tfx")?, 12, 4, 3)?,
            tressfx_prefix(&read("tressfx/Ratboy_mohawk_v4.tfx")?, 12, 4, 2)?,
        ],
        Target::Import(HairFormat::CyHair) => {
            let real = first_strands(&read("cyhair/ratboy_mohawk.hair")?, HairFormat::CyHair, 3)?;
            let helix = helix_strands(3, 5);
            vec![hair(0x1f, &helix), hair(0x02, &helix), hair(0x03, &real), hair(0x07, &helix)]
        }
        Target::Import(HairFormat::Usc) => vec![usc_prefix(&read("usc/harolongo.data")?, 6)?],
        Target::Import(HairFormat::Obj) => vec![OBJ_CURVES.as_bytes().to_vec()],
        Target::Import(HairFormat::Pbrt) => vec![PBRT.as_bytes().to_vec()],
        Target::Import(HairFormat::Mitsuba) => vec![MITSUBA.as_bytes().to_vec()],
        Target::Import(HairFormat::Usd) => {
            let usdc = read("usd/tinyusdz_hair-blender-2.83.usdc")?;
            vec![
                read("usd/tinyusdz_hair-blender-2.83.usda")?,
                usdz("hair.usdc", &usdc),
                usdc,
                read("usd/tinyusdz_curves-blender-2.93.usdc")?,
            ]
        }
        Target::Import(HairFormat::Alembic) => {
            vec![read("alembic/cortex_curves.abc")?, read("alembic/alembic_pybind_curves1.abc")?]
        }
        Target::SegmentFile => segment_files().map_err(io::Error::other)?,
        Target::Scene => SCENES.iter().map(|s| s.as_bytes().to_vec()).collect(),
        Target::MeshObj => MESHES.iter().map(|s| s.as_bytes().to_vec()).collect(),
    })
}

const OBJ_CURVES: &str = "# polylines\nv 0 0 0\nv 0 1 0\nv 0 2 0.5\nvt 0 0\nl 1 2 3\no second\n\
    v 1 0 0\nv 1 1 0\nv 1 2 0\nl -3/1 -2/1 -1/1\nv 2 0 0\nv 2 1 0\nl 7 8\nl 8 1\nf 1 2 3\n";

const PBRT: &str = "# curves\nLookAt 0 0 5 0 0 0 0 1 0\nWorldBegin\nAttributeBegin\n\
    Material \"hair\" \"float eumelanin\" [ 1.3 ]\n\
    Shape \"curve\" \"string type\" [ \"cylinder\" ] \"point3 P\" [ 0 0 0 0.5 1 0 -0.5 2 0 0 3 0 ] \"float width0\" [ 0.02 ] \"float width1\" [ 0.01 ]\n\
    Shape \"curve\" \"string basis\" \"bspline\" \"point P\" [ 1 0 0 1.5 1 0 0.5 2 0 1 3 0 1 4 1 ] \"float width\" 0.01\n\
    Shape \"curve\" \"integer degree\" 2 \"point P\" [ 2 0 0 3 1 0 2 2 0 ] \"string type\" \"flat\"\n\
    Shape \"curve\" \"string basis\" \"bezier\" \"point3 P\" [ 0 0 0 1 1 1 2 2 2 3 3 3 ] \"normal N\" [ 0 0 1 0 0 1 ]\n\
    Shape \"trianglemesh\" \"point3 P\" [ 0 0 0 1 0 0 0 1 0 ] \"integer indices\" [ 0 1 2 ]\n\
    AttributeEnd\n";

const MITSUBA: &str =
    "# x y z radius\n0 0 0 0.01\n0 1 0 0.01\n0 2 0.5 0.005\n\n1 0 0\n1 1 0\n\n\n2,0,0,0.1\n2,1,0,0.1\n";

const SCENES: [&str; 5] = [
    "ambient = [0.04, 0.04, 0.05]\nbackground = [0.09, 0.1, 0.12]\n\
     [camera]\norigin = [0.3, 0.1, 0.7]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 1.0, 0.0]\nfov_y_deg = 38.0\nwidth = 64\nheight = 48\n\
     [[light]]\nname = \"key\"\ntype = \"spot\"\nposition = [0.7, 0.8, 0.9]\ndirection = [-0.7, -0.9, -0.9]\ncone_deg = 22.0\n\
     penumbra_deg = 6.0\nintensity = [5.0, 4.7, 4.3]\nshadow = { resolution = 256, filter_radius = 1.5, samples = 16 }\n\
     [[hair]]\nname = \"scalp\"\ngenerate = { preset = \"tiny\", strands = 20, points_per_strand = 4 }\n\
     material = { colour = [0.3, 0.17, 0.08], kd = 0.8, ks = 0.35, exponent = 60.0, ka = 1.0 }\n\
     [[object]]\ntype = \"sphere\"\nradius = 1.0\ntransform = { scale = [0.085, 0.1, 0.095] }\n\
     [[object]]\ntype = \"plane\"\npoint = [0.0, -0.3, 0.0]\nnormal = [0.0, 1.0, 0.0]\nsize = 4.0\n",
    "units = \"cm\"\n[[hair]]\nfile = \"hair.hsf\"\nunits = \"mm\"\nfile_colours = true\nradius_scale = 2.0\n\
     transform = { translate = [0.0, 1.0, 0.0], rotate_axis_deg = [0.0, 1.0, 0.0, 30.0], scale = 1.5 }\n\
     [[object]]\ntype = \"mesh\"\nfile = \"mesh.obj\"\nunits = \"m\"\n\
     [[light]]\ntype = \"directional\"\ndirection = [0.8, -0.25, -0.55]\nintensity = [0.25, 0.3, 0.4]\n\
     shadow = { technique = \"opacity\", layers = 8, layer_depth = 0.01 }\n",
    "default_lights = false\nplate = \"plate.exr\"\n[[hair]]\nfile = \"strands.txt\"\n",
    "[animation]\nstart = 1\nend = 2\nfps = 24.0\n\
     [camera]\nfov_y_deg = 30.0\nanimate = { origin = { keys = [{ frame = 1, value = [0.0, 0.0, 3.0] }, \
     { frame = 2, value = [1.0, 0.0, 3.0] }] }, target = { keys = [{ frame = 1, value = [0.0, 0.0, 0.0] }] } }\n\
     [[hair]]\nfile = \"hair.{frame:04}.hsf\"\n\
     animate = { rotate_axis_deg = { keys = [{ frame = 1, value = [0.0, 1.0, 0.0, 0.0] }, { frame = 2, value = [0.0, 1.0, 0.0, 90.0] }] } }\n\
     [[light]]\ntype = \"point\"\nposition = [1.0, 2.0, 3.0]\nintensity = [1.0, 1.0, 1.0]\n\
     animate = { intensity = { keys = [{ frame = 1, value = [0.0, 0.0, 0.0] }, { frame = 2, value = [2.0, 2.0, 2.0] }] } }\n",
    "[[hair]]\ngenerate = { preset = \"curly\", strands = 8, seed = 7, colour = [0.1, 0.05, 0.02] }\n\
     [[hair]]\ngenerate = { preset = \"paper\", strands = 4, segments_total = 30 }\n",
];

const MESHES: [&str; 2] = [
    "# a quad and a triangle\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nvt 0 0\nf 1/1/1 2/1/1 3/1/1 4/1/1\nf -1 -2 -3\n",
    "o tet\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\ng x\nusemtl m\ns 1\n",
];

fn short(what: &str) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, format!("seed source {what} is shorter than expected"))
}

fn u32_at(b: &[u8], at: usize) -> io::Result<u32> {
    Ok(u32::from_le_bytes(b.get(at..at + 4).ok_or_else(|| short("header"))?.try_into().expect("4 bytes")))
}

/// A USC file's first `n` strands, with its strand count rewritten.
fn usc_prefix(all: &[u8], n: usize) -> io::Result<Vec<u8>> {
    let mut at = 4;
    for _ in 0..n {
        at += 4 + 12 * u32_at(all, at)? as usize;
    }
    let mut out = (n as i32).to_le_bytes().to_vec();
    out.extend_from_slice(all.get(4..at).ok_or_else(|| short("usc"))?);
    Ok(out)
}

/// A TressFX binary file's first `n` strands: the header up to the vertex data
/// (whose offset is the u32 at `offset_at`) and `n` strands of `stride` floats a
/// vertex, with the strand count rewritten.
fn tressfx_prefix(all: &[u8], offset_at: usize, stride: usize, n: u32) -> io::Result<Vec<u8>> {
    let per = u32_at(all, 8)? as usize;
    let offset = u32_at(all, offset_at)? as usize;
    let mut out = all.get(..offset + n as usize * per * stride * 4).ok_or_else(|| short("tressfx"))?.to_vec();
    out[4..8].copy_from_slice(&n.to_le_bytes());
    Ok(out)
}

/// A TressFX ASCII file's header and first `n` strands, `numStrands` rewritten.
fn ascii_prefix(all: &[u8], n: usize) -> io::Result<Vec<u8>> {
    let text = std::str::from_utf8(all).map_err(|_| short("tressfx ascii (not UTF-8)"))?;
    let cut = text.find(&format!("strand {n} ")).ok_or_else(|| short("tressfx ascii"))?;
    let mut out = String::new();
    for line in text[..cut].lines() {
        if line.starts_with("numStrands ") {
            out.push_str(&format!("numStrands {n}\n"));
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    Ok(out.into_bytes())
}

/// The first `n` strands' points of a real file.
fn first_strands(all: &[u8], format: HairFormat, n: usize) -> io::Result<Vec<Vec<Vec3>>> {
    let mut out = Vec::new();
    let enough = || ImportError::invalid(Path::new("seed"), crate::Place::Whole, "enough strands");
    let result = import::import_bytes(Path::new("seed"), all, format, &mut |s: &Strand| {
        out.push(s.points.clone());
        if out.len() == n { Err(enough()) } else { Ok(()) }
    });
    match result {
        _ if out.len() == n => Ok(out),
        Err(e) => Err(io::Error::new(io::ErrorKind::InvalidData, e.to_string())),
        Ok(_) => Err(short("hair file")),
    }
}

/// `n` helical strands of `len` points each, side by side (seeds and mutation tests).
pub fn helix_strands(n: usize, len: usize) -> Vec<Vec<Vec3>> {
    (0..n)
        .map(|s| {
            (0..len)
                .map(|k| {
                    let t = k as f32 * 0.4 + s as f32;
                    Vec3::new(t.cos() + s as f32, k as f32 * 0.1, t.sin())
                })
                .collect()
        })
        .collect()
}

/// A HAIR file with the given flags (segments, points, thickness, transparency,
/// colours), each present array filled in.
pub fn hair(flags: u32, strands: &[Vec<Vec3>]) -> Vec<u8> {
    let points: Vec<Vec3> = strands.iter().flatten().copied().collect();
    let mut b = b"HAIR".to_vec();
    let default_segments = strands[0].len() as u32 - 1;
    for v in [strands.len() as u32, points.len() as u32, flags, default_segments] {
        b.extend(v.to_le_bytes());
    }
    for v in [0.02f32, 1.0, 0.4, 0.3, 0.2] {
        b.extend(v.to_le_bytes());
    }
    b.resize(128, 0);
    if flags & 1 != 0 {
        for s in strands {
            b.extend((s.len() as u16 - 1).to_le_bytes());
        }
    }
    let mut floats = |v: &mut dyn Iterator<Item = f32>| v.for_each(|x| b.extend(x.to_le_bytes()));
    if flags & 2 != 0 {
        floats(&mut points.iter().flat_map(glam::Vec3::to_array));
    }
    if flags & 4 != 0 {
        floats(&mut (0..points.len()).map(|i| 0.01 + i as f32 * 1e-4));
    }
    if flags & 8 != 0 {
        floats(&mut (0..points.len()).map(|_| 0.5));
    }
    if flags & 16 != 0 {
        floats(&mut (0..points.len()).flat_map(|i| [0.1, 0.2, i as f32 / 100.0]));
    }
    b
}

/// A usdz package holding one stored (uncompressed) layer, its data aligned to
/// 64 bytes with the padding extra field usdz writers use.
pub fn usdz(name: &str, layer: &[u8]) -> Vec<u8> {
    let crc = crc32fast::hash(layer);
    let pad = (64 - (30 + name.len() + 4) % 64) % 64;
    let mut local = Vec::new();
    let entry = |out: &mut Vec<u8>, signature: u32, central: bool| {
        out.extend(signature.to_le_bytes());
        if central {
            out.extend(20u16.to_le_bytes()); // made by
        }
        out.extend(20u16.to_le_bytes()); // needed to extract
        out.extend([0u8; 6]); // flags, method (stored), time
        out.extend(0x21u16.to_le_bytes()); // date: 1980-01-01
        out.extend(crc.to_le_bytes());
        out.extend((layer.len() as u32).to_le_bytes());
        out.extend((layer.len() as u32).to_le_bytes());
        out.extend((name.len() as u16).to_le_bytes());
        let extra = if central { 0 } else { 4 + pad as u16 };
        out.extend(extra.to_le_bytes());
        if central {
            out.extend([0u8; 14]); // comment length, disk, attributes, local header at 0
        }
        out.extend(name.as_bytes());
        if !central {
            out.extend(0x1986u16.to_le_bytes());
            out.extend((pad as u16).to_le_bytes());
            out.extend(std::iter::repeat_n(0u8, pad));
        }
    };
    entry(&mut local, 0x0403_4b50, false);
    local.extend_from_slice(layer);
    let directory_at = local.len() as u32;
    entry(&mut local, 0x0201_4b50, true);
    let directory_len = local.len() as u32 - directory_at;
    local.extend(0x0605_4b50u32.to_le_bytes());
    local.extend([0, 0, 0, 0, 1, 0, 1, 0]);
    local.extend(directory_len.to_le_bytes());
    local.extend(directory_at.to_le_bytes());
    local.extend([0, 0]);
    local
}

/// Small segment files: several chunks, raw and zstd, with and without radii
/// and colours.
fn segment_files() -> Result<Vec<Vec<u8>>, crate::ingest::format::FormatError> {
    let mut out = Vec::new();
    for (codec, colour, radii) in [(Codec::Raw, true, true), (Codec::Zstd(3), true, false), (Codec::Raw, false, false)]
    {
        let params = HairParams {
            strands: 6,
            points_per_strand: 5,
            colour: colour.then_some([0.3, 0.2, 0.1]),
            ..HairParams::preset("tiny").expect("a preset")
        };
        let options = WriterOptions { chunk_points: 12, codec, ..Default::default() };
        if radii {
            out.push(crate::ingest::hairgen::write_memory(&params, "seed.hsf", options)?);
        } else {
            let mut w = SegmentFileWriter::in_memory("seed.hsf", options)?;
            for s in helix_strands(4, 4) {
                w.push_strand(&s, RadiusSpec::Constant(0.01), colour.then_some([0.5, 0.4, 0.3]))?;
            }
            out.push(w.finish_to_memory()?.0);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_made_usdz_is_a_usd_package() {
        let z = usdz("a.usdc", b"PXR-USDC-not-really");
        use crate::ingest::import::usd::{LayerKind, layer_kind};
        assert!(matches!(layer_kind(&z[..64]), Some(LayerKind::Usdz)));
        let start = 30 + 6 + 4 + u16::from_le_bytes([z[30 + 6 + 2], z[30 + 6 + 3]]) as usize;
        assert_eq!(start % 64, 0);
        assert!(z[start..].starts_with(b"PXR-USDC"));
    }
}
