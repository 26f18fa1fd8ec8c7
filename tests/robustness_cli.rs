//! Bad input through the command line (issue 7 §1): sky images, OBJ files and image sizes. Each
//! case exits non-zero with one message naming the file and the problem, and never panics.

use std::path::{Path, PathBuf};
use std::process::Command;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-robust-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

const CAMERA: &str =
    "[camera]\neye = [0.0, 2.0, 8.0]\ntarget = [0.0, 1.0, 0.0]\nwidth = 32\nheight = 24\n";

/// Writes `scene.toml` (and `files`) into a fresh folder, renders it, and checks a clean failure
/// whose message contains every needle.
fn fails(name: &str, scene: &str, files: &[(&str, &[u8])], extra: &[&str], needles: &[&str]) {
    let d = dir(name);
    for (f, bytes) in files {
        std::fs::write(d.join(f), bytes).unwrap();
    }
    let scene_path = d.join("scene.toml");
    std::fs::write(&scene_path, scene).unwrap();
    let out_png = d.join("out.png");
    let run = Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args([
            "render",
            scene_path.to_str().unwrap(),
            "--out",
            out_png.to_str().unwrap(),
        ])
        .args(extra)
        .env(
            "XDG_RUNTIME_DIR",
            std::env::var("XDG_RUNTIME_DIR").unwrap_or("/tmp".into()),
        )
        .output()
        .expect("run sylva");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "{name}: should fail");
    assert!(!stderr.contains("panicked"), "{name}: panicked:\n{stderr}");
    assert!(
        !Path::new(&out_png).exists(),
        "{name}: wrote an image anyway"
    );
    let error_lines = stderr.lines().filter(|l| l.starts_with("error:")).count();
    assert_eq!(error_lines, 1, "{name}: one error message:\n{stderr}");
    for n in needles {
        assert!(stderr.contains(n), "{name}: message lacks `{n}`:\n{stderr}");
    }
}

#[test]
fn bad_sky_images() {
    let sky = |file: &str| format!("{CAMERA}[sky]\nmodel = \"equirect\"\nfile = \"{file}\"\n");
    fails("sky-missing", &sky("nope.exr"), &[], &[], &["nope.exr"]);
    fails(
        "sky-corrupt",
        &sky("bad.exr"),
        &[("bad.exr", b"this is not an EXR")],
        &[],
        &["bad.exr"],
    );
}

#[test]
fn bad_obj_files() {
    let species = "[sun]\nelevation_deg = 40.0\n[[species]]\nname = \"t\"\nobj = \"t.obj\"\nleaf_material = \"Leaves\"\n[[tree]]\nspecies = \"t\"\nposition = [0.0, 0.0, 0.0]\n";
    let scene = format!("{CAMERA}{species}");
    let mtl: (&str, &[u8]) = (
        "m.mtl",
        b"newmtl Leaves\nKd 0.2 0.5 0.1\nnewmtl Bark\nKd 0.3 0.2 0.1\n",
    );
    let cases: [(&str, &[u8], &str); 4] = [
        ("obj-empty", b"mtllib m.mtl\n# nothing\n", "no triangles"),
        (
            "obj-no-leaf-material",
            b"mtllib m.mtl\nusemtl Bark\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
            "Leaves",
        ),
        (
            "obj-huge-index",
            b"mtllib m.mtl\nusemtl Leaves\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999\n",
            "t.obj",
        ),
        (
            "obj-missing-vertex",
            b"mtllib m.mtl\nusemtl Leaves\nv 0 0 0\nv 1 0 0\nf 1 2 3\n",
            "t.obj",
        ),
    ];
    for (name, obj, needle) in cases {
        fails(
            name,
            &scene,
            &[("t.obj", obj), mtl],
            &[],
            &["t.obj", needle],
        );
    }
}

#[test]
fn image_sizes_out_of_range() {
    let scene = format!("{CAMERA}[sun]\nelevation_deg = 40.0\n");
    fails(
        "size-zero",
        &scene,
        &[],
        &["--set", "camera.width=0"],
        &["camera.width"],
    );
    fails(
        "size-huge",
        &scene,
        &[],
        &["--set", "camera.width=100000"],
        &["100000"],
    );
}

#[test]
fn camera_looking_at_itself() {
    let scene =
        "[camera]\neye = [1.0, 2.0, 3.0]\ntarget = [1.0, 2.0, 3.0]\n[sun]\nelevation_deg = 40.0\n";
    fails("eye-target", scene, &[], &[], &["scene.toml", "camera"]);
}

/// A reader that stops early (`sylva render --json | head -c 1`): the data written into a closed
/// pipe ends the command quietly and successfully, as for any Unix tool, without a panic.
#[test]
fn a_closed_standard_output_ends_the_command_quietly() {
    use std::process::Stdio;
    let d = dir("pipe");
    let mut child = Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args(["render", "--json", "--out"])
        .arg(d.join("out.png"))
        .args(["--set", "camera.width=16", "--set", "camera.height=12"])
        .env(
            "XDG_RUNTIME_DIR",
            std::env::var("XDG_RUNTIME_DIR").unwrap_or("/tmp".into()),
        )
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run sylva");
    // Close the read end before sylva writes its JSON.
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("wait for sylva");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && !stderr.contains("panicked"),
        "status {:?}, stderr: {stderr}",
        out.status
    );
    assert!(d.join("out.png").exists(), "the image is still written");
}
