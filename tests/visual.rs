//! Output for looking: OBJ and VTK frame sequences, PNG pictures and animated GIFs of a run.
//!
//! Set `STIFFBENCH_VISUAL_DIR=/some/dir` to keep the files (otherwise they go to a temporary
//! folder).

use std::fs;
use std::path::{Path, PathBuf};
use stiffbench::generate::{Chain, ClothGrid, Plane, SpringParams, Structure, SystemOptions};
use stiffbench::output::image::{write_gif, write_png, write_png_frame, GifOptions, RenderOptions, View};
use stiffbench::output::obj::{write_obj_sequence, Frames, Topology};
use stiffbench::output::vtk::write_vtk_sequence;
use stiffbench::run::{simulate, Outcome, RunConfig};

struct Out {
    _tmp: Option<tempfile::TempDir>,
    dir: PathBuf,
}

fn out_dir(name: &str) -> Out {
    match std::env::var_os("STIFFBENCH_VISUAL_DIR") {
        Some(d) => {
            let dir = PathBuf::from(d).join(name);
            fs::create_dir_all(&dir).unwrap();
            Out { _tmp: None, dir }
        }
        None => {
            let tmp = tempfile::tempdir().unwrap();
            let dir = tmp.path().to_path_buf();
            Out { _tmp: Some(tmp), dir }
        }
    }
}

/// A 8x8 cloth, horizontal, pinned at its two top corners, falling for 1 s under implicit Euler;
/// records every 5th step: 13 records.
fn falling_cloth() -> (Structure, Outcome) {
    let mut g = ClothGrid::new(1.0, 1.0, 8, 8, 1.0);
    g.plane = Plane::XY;
    g.structural = Some(SpringParams::new(2000.0, 2.0));
    g.shear = Some(SpringParams::new(2000.0, 2.0));
    g.bend = Some(SpringParams::new(50.0, 0.2));
    let s = g.pin_top_corners().build().unwrap();
    let (sys, state) = s.to_system(&SystemOptions::with_gravity([0.0, 0.0, -9.81]));
    let mut cfg = RunConfig::new("implicit-euler", 1.0 / 60.0, 1.0);
    cfg.every = 5;
    let out = simulate(&sys, state, &cfg);
    assert_eq!(out.summary.status, "completed", "{:?}", out.summary.reason);
    assert_eq!(out.record.times.len(), 13);
    (s, out)
}

fn lines_starting(text: &str, tag: &str) -> usize {
    text.lines().filter(|l| l.starts_with(tag)).count()
}

#[test]
fn obj_sequence_has_every_frame_with_the_right_counts() {
    let (s, out) = falling_cloth();
    let o = out_dir("obj");
    let frames = Frames::from_record(&out.record, 3);
    assert_eq!((frames.len(), frames.n_particles()), (13, 64));
    let topo = s.topology();
    let paths = write_obj_sequence(&o.dir, "cloth", &frames, &topo, 1, 0).unwrap();
    assert_eq!(paths.len(), 13);
    assert!(paths[12].ends_with("cloth_00012.obj"));
    for (k, p) in paths.iter().enumerate() {
        let text = fs::read_to_string(p).unwrap();
        assert_eq!(lines_starting(&text, "v "), 64);
        assert_eq!(lines_starting(&text, "l "), s.springs.len());
        assert_eq!(lines_starting(&text, "f "), 2 * 7 * 7);
        // the vertices are the recorded positions
        let first: Vec<f64> = text.lines().find(|l| l.starts_with("v ")).unwrap()[2..]
            .split_whitespace()
            .map(|t| t.parse().unwrap())
            .collect();
        assert_eq!(first, frames.point(k, 0).to_vec());
        // indices are 1-based and in range
        for l in text
            .lines()
            .filter(|l| l.starts_with("f ") || l.starts_with("l "))
        {
            for t in l[2..].split_whitespace() {
                let i: usize = t.parse().unwrap();
                assert!((1..=64).contains(&i));
            }
        }
    }
    // a stride and a cap
    let sub = out_dir("obj_stride");
    let paths = write_obj_sequence(&sub.dir, "c", &frames, &topo, 4, 0).unwrap();
    assert_eq!(paths.len(), 4); // records 0, 4, 8, 12
    let paths = write_obj_sequence(&sub.dir, "d", &frames, &topo, 1, 3).unwrap();
    assert_eq!(paths.len(), 3);
}

#[test]
fn vtk_sequence_has_the_right_points_and_cells() {
    let (s, out) = falling_cloth();
    let o = out_dir("vtk");
    let frames = Frames::from_record(&out.record, 3);
    let topo = s.topology();
    let paths = write_vtk_sequence(&o.dir, "cloth", &frames, &topo, 2, 0).unwrap();
    assert_eq!(paths.len(), 7); // records 0, 2, ..., 12
    let n_springs = s.springs.len();
    for (k, p) in paths.iter().enumerate() {
        let text = fs::read_to_string(p).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "# vtk DataFile Version 3.0");
        assert_eq!(lines[2], "ASCII");
        assert_eq!(lines[3], "DATASET POLYDATA");
        assert_eq!(lines[6].parse::<f64>().unwrap(), frames.times[2 * k]);
        let header = |tag: &str| -> Vec<usize> {
            let l = lines
                .iter()
                .find(|l| l.starts_with(tag))
                .unwrap_or_else(|| panic!("no {tag}"));
            l.split_whitespace()
                .skip(1)
                .filter_map(|t| t.parse().ok())
                .collect()
        };
        assert_eq!(header("POINTS "), vec![64]);
        assert_eq!(header("VERTICES "), vec![64, 128]);
        assert_eq!(header("LINES "), vec![n_springs, 3 * n_springs]);
        assert_eq!(header("POLYGONS "), vec![98, 4 * 98]);
        assert_eq!(header("POINT_DATA "), vec![64]);
        // the numbers of rows after each header agree with it
        let at = |tag: &str| lines.iter().position(|l| l.starts_with(tag)).unwrap();
        assert_eq!(at("VERTICES ") - at("POINTS ") - 1, 64);
        assert_eq!(at("LINES ") - at("VERTICES ") - 1, 64);
        assert_eq!(at("POLYGONS ") - at("LINES ") - 1, n_springs);
        assert_eq!(at("POINT_DATA ") - at("POLYGONS ") - 1, 98);
        assert!(lines[at("POLYGONS ") + 1].starts_with("3 "));
        assert_eq!(lines.len(), at("POINT_DATA ") + 1 + 1 + 64 + 2 + 64);
    }
}

fn decode_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::io::BufReader::new(fs::File::open(path).unwrap());
    let mut reader = png::Decoder::new(file).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

fn non_white(rgb: &[u8]) -> usize {
    rgb.chunks(3).filter(|p| p != &[255, 255, 255]).count()
}

#[test]
fn png_of_the_last_frame_decodes_and_shows_the_cloth() {
    let (s, out) = falling_cloth();
    let o = out_dir("png");
    let frames = Frames::from_record(&out.record, 3);
    let topo = s.topology();
    let pinned: Vec<usize> = (0..s.n_particles()).filter(|&p| s.fixed[p]).collect();
    for (view, name) in [
        (View::Isometric, "iso"),
        (View::XZ, "xz"),
        (View::XY, "xy"),
        (View::YZ, "yz"),
    ] {
        let mut opts = RenderOptions::new(320, 240, view);
        opts.highlight = pinned.clone();
        let path = o.dir.join(format!("cloth_{name}.png"));
        write_png_frame(&path, &frames, frames.len() - 1, &topo, &opts).unwrap();
        let (w, h, rgb) = decode_png(&path);
        assert_eq!((w, h), (320, 240));
        assert_eq!(rgb.len(), 320 * 240 * 3);
        let drawn = non_white(&rgb);
        assert!(drawn > 2000, "{name}: only {drawn} pixels drawn");
        assert!(drawn < 320 * 240, "{name}: no background left");
        // the margin stays background (auto-fit keeps everything inside)
        let row = |y: usize| &rgb[y * 320 * 3..(y + 1) * 320 * 3];
        assert_eq!(non_white(row(0)), 0, "{name}");
        assert_eq!(non_white(row(239)), 0, "{name}");
        // pinned particles are drawn red somewhere
        assert!(rgb.chunks(3).any(|p| p == [220, 30, 30]), "{name}");
    }
    // the initial frame too, with hard edges: lines only, every pixel background or line colour
    let mut opts = RenderOptions::new(200, 200, View::XY);
    opts.antialias = false;
    opts.draw_triangles = false;
    opts.point_radius = 0.0;
    let path = o.dir.join("cloth_lines.png");
    write_png_frame(&path, &frames, 0, &topo, &opts).unwrap();
    let (_, _, rgb) = decode_png(&path);
    assert!(rgb.chunks(3).all(|p| p == [255, 255, 255] || p == [40, 40, 40]));
    assert!(non_white(&rgb) > 500);
}

#[test]
fn png_of_a_2d_chain_and_bad_topology() {
    let s = Chain::new(12, &[0.0, 0.0], &[1.0, -0.5], 0.1, 1.0)
        .build()
        .unwrap();
    let o = out_dir("chain");
    let path = o.dir.join("chain.png");
    let opts = RenderOptions::new(160, 120, View::XY);
    write_png(&path, &s.x, 2, &s.topology(), &opts).unwrap();
    let (w, h, rgb) = decode_png(&path);
    assert_eq!((w, h), (160, 120));
    assert!(non_white(&rgb) > 100);
    // a topology that names a particle that does not exist is refused
    let bad = Topology {
        lines: vec![[0, 12]],
        triangles: vec![],
    };
    assert!(write_png(&o.dir.join("bad.png"), &s.x, 2, &bad, &opts).is_err());
}

fn gif_frames(path: &Path) -> (u16, u16, usize, Vec<usize>) {
    let mut dec = gif::Decoder::new(fs::File::open(path).unwrap()).unwrap();
    let (w, h) = (dec.width(), dec.height());
    let mut n = 0;
    let mut drawn = Vec::new();
    // the background is palette entry 215 (white in the colour cube)
    while let Some(f) = dec.read_next_frame().unwrap() {
        n += 1;
        drawn.push(f.buffer.iter().filter(|&&i| i != 215).count());
    }
    (w, h, n, drawn)
}

#[test]
fn gif_has_the_expected_number_of_frames() {
    let (s, out) = falling_cloth();
    let o = out_dir("gif");
    let frames = Frames::from_record(&out.record, 3);
    let topo = s.topology();
    let opts = RenderOptions::new(160, 120, View::Isometric);
    for (every, max, expect) in [
        (1usize, 0usize, 13usize),
        (4, 0, 4),
        (1, 6, 6),
        (5, 2, 2),
        (20, 0, 1),
    ] {
        let path = o.dir.join(format!("cloth_{every}_{max}.gif"));
        let gopts = GifOptions {
            every,
            max_frames: max,
            delay_cs: 5,
            repeat: true,
        };
        let n = write_gif(&path, &frames, &topo, &opts, &gopts).unwrap();
        assert_eq!(n, expect);
        let (w, h, count, drawn) = gif_frames(&path);
        assert_eq!((w, h), (160, 120));
        assert_eq!(count, expect, "every {every}, max {max}");
        assert!(drawn.iter().all(|&d| d > 200 && d < 160 * 120), "{drawn:?}");
    }
}

/// The topology the command line draws, read off a scene's system: springs as lines, 3-particle
/// elements as triangles, each once.
#[test]
fn topology_of_a_scene_from_its_force_elements() {
    use stiffbench::output::topology_of;
    let text = r#"
dim = 3
[[cloth]]
width = 1.0
height = 1.0
nx = 4
ny = 3
mass = 1.0
structural = { ks = 10.0 }
shear = { ks = 10.0 }
stretch_energy = { ks_u = 10.0, ks_v = 10.0 }
shear_energy = { ks = 1.0 }
bend_energy = { ks = 1.0 }
"#;
    let sc = stiffbench::scene::load_str(text, "topo.toml", &[]).unwrap();
    let topo = topology_of(&sc.system);
    // structural 3*3 + 4*2 = 17, shear 2*3*2 = 12 lines; stretch (u, v) and shear share 12 triangles
    assert_eq!(topo.lines.len(), 17 + 12);
    assert_eq!(topo.triangles.len(), 2 * 3 * 2);
}

/// `stiffbench run --frames obj|vtk --image F.png --gif F.gif --view ...`
#[test]
fn cli_run_writes_frames_png_and_gif() {
    let o = out_dir("cli");
    let scene = o.dir.join("drape.toml");
    fs::write(
        &scene,
        r#"
dim = 3
gravity = [0.0, 0.0, -9.81]
[integrator]
name = "implicit-euler"
dt = 0.02
t_end = 0.4
[[cloth]]
width = 1.0
height = 1.0
nx = 6
ny = 6
mass = 1.0
plane = "xy"
pin = ["top-left", "top-right"]
structural = { ks = 300.0, kd = 1.0 }
shear = { ks = 300.0, kd = 1.0 }
"#,
    )
    .unwrap();
    let bin = env!("CARGO_BIN_EXE_stiffbench");
    for (format, view) in [("obj", "iso"), ("vtk", "xz")] {
        let out = o.dir.join(format!("run-{format}"));
        let png = o.dir.join(format!("final-{format}.png"));
        let gif = o.dir.join(format!("run-{format}.gif"));
        let st = std::process::Command::new(bin)
            .args([
                "run",
                scene.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "--frames",
                format,
                "--view",
                view,
            ])
            .args(["--image", png.to_str().unwrap(), "--gif", gif.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
        // 20 steps recorded every step: 21 frames
        let n = fs::read_dir(out.join("frames"))
            .unwrap()
            .filter(|e| e.as_ref().unwrap().path().extension().unwrap() == format)
            .count();
        assert_eq!(n, 21);
        let first = fs::read_to_string(out.join(format!("frames/frame_00000.{format}"))).unwrap();
        if format == "obj" {
            assert_eq!(lines_starting(&first, "v "), 36);
            assert_eq!(lines_starting(&first, "l "), 6 * 5 * 2 + 2 * 5 * 5);
        } else {
            assert!(first.contains("POINTS 36 double"), "{first}");
            assert!(
                first.contains(&format!("LINES {} ", 6 * 5 * 2 + 2 * 5 * 5)),
                "{first}"
            );
        }
        let (w, h, rgb) = decode_png(&png);
        assert_eq!((w, h), (640, 480));
        assert!(non_white(&rgb) > 1000);
        let (gw, gh, frames, _) = gif_frames(&gif);
        assert_eq!((gw, gh, frames), (640, 480, 21));
        assert!(out.join("summary.json").exists());
    }
    // bad flags: exit 2, naming the file and the flag, before anything runs
    for (args, key) in [
        (vec!["--view", "top"], "--view"),
        (vec!["--frames", "ply"], "--frames"),
        (vec!["--image", "final.jpg"], "--image"),
        (vec!["--gif", "run.png"], "--gif"),
    ] {
        let out = o.dir.join("bad");
        let st = std::process::Command::new(bin)
            .args(["run", scene.to_str().unwrap(), "--out", out.to_str().unwrap()])
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(st.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&st.stderr);
        assert!(err.contains(&format!("{}: {key}: ", scene.display())), "{err}");
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
}
