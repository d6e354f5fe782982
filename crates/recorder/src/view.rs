//! What a recording shows of the robot: its frames (named after the URDF's
//! links, so Foxglove's URDF layer can draw the same file on them), how each
//! joint moves its frame, and the desired tip path as a 3-D polyline. Built
//! once, before recording, from either scenario format: the SCARA's
//! ([`ArmView::of_scara`]) or any URDF arm's ([`ArmView::of_arm`]); and
//! [`RecordTarget`] reads either file for the recorder and the bridge's
//! remote recorder alike.

use crate::scene::{BASE_FRAME, LINK1_FRAME, LINK2_FRAME, PATH_POINTS, TIP_FRAME};
use crate::RecordError;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pointwise_core::control::{ArmPath, Joints, SupportedJoints};
use pointwise_core::model::chain::{ChainJoint, JointKind, JointVector};
use pointwise_core::model::ScaraParams;
use pointwise_core::path::{AnyPath, JointPath, Path as _};
use pointwise_driver::config::arm::is_arm_file;
use pointwise_driver::config::{
    dispatch, ArmScenario, Config, ConfigError, IpcConfig, Scenario, WithJointCount,
};
use pointwise_driver::urdf::{LinkVisual, VisualShape};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// One moving joint as the view draws it: the frame it moves (`child_frame`)
/// relative to the frame it sits on (`parent_frame`).
#[derive(Debug, Clone, PartialEq)]
pub struct ViewJoint {
    /// The frame the joint sits on (the base link or the previous joint's link).
    pub parent_frame: String,
    /// The frame it moves (its URDF link).
    pub child_frame: String,
    /// Where it sits in the parent frame at q = 0 (m) and how it moves
    /// (revolute about / prismatic along its axis).
    pub joint: ChainJoint,
}

/// The fixed tip frame on the last moving link.
#[derive(Debug, Clone, PartialEq)]
pub struct TipFrame {
    /// The frame it is fixed to (the last joint's link).
    pub parent_frame: String,
    /// Its own name (the tip link).
    pub child_frame: String,
    /// Its pose in the parent frame (m).
    pub placement: Isometry3<f64>,
}

/// What the arm looks like, for the transforms and the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmView {
    /// The root frame (the URDF's base link), in which the tip poses and the
    /// path are given.
    pub base_frame: String,
    /// Moving joints, base to tip.
    pub joints: Vec<ViewJoint>,
    /// The tip frame; `None` when the tip is the last link's own frame.
    pub tip: Option<TipFrame>,
    /// The desired tip path in the base frame (m), sampled at
    /// [`PATH_POINTS`] instants over the path's duration.
    pub path_m: Vec<[f64; 3]>,
    /// The arm's true geometry: the URDF's visuals with their mesh files
    /// read in (empty for the SCARA, drawn as boxes).
    pub models: Vec<ViewModel>,
    /// Why a URDF visual is not drawn (one line each: a mesh file missing,
    /// too large, of a format Foxglove cannot embed, or a `package://` path).
    pub model_warnings: Vec<String>,
}

/// One URDF visual as the viewer gets it: placed in one of the view's
/// frames, a mesh with its file's bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewModel {
    /// The visual, placed in its frame (see [`LinkVisual`]).
    pub visual: LinkVisual,
    /// For a mesh: its file's bytes and their media type (`None` for a box,
    /// cylinder or sphere).
    pub mesh: Option<MeshData>,
}

/// A mesh file's content as Foxglove's `ModelPrimitive` embeds it.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshData {
    /// The media type Foxglove loads it by (`model/vnd.collada+xml`, …).
    pub media_type: &'static str,
    /// The file's bytes (shared between the visuals that use one file).
    pub bytes: foxglove::bytes::Bytes,
}

/// Largest mesh file embedded (bytes): a recording carries each mesh once.
pub const MAX_MESH_BYTES: u64 = 32 * 1024 * 1024;

/// The media type of a self-contained mesh file Foxglove's 3D panel loads
/// from embedded data, by extension: COLLADA, STL, binary glTF, OBJ.
/// (A `.gltf` refers to buffers beside it and cannot be embedded alone.)
pub fn mesh_media_type(filename: &str) -> Option<&'static str> {
    let extension = Path::new(filename)
        .extension()?
        .to_str()?
        .to_ascii_lowercase();
    match extension.as_str() {
        "dae" => Some("model/vnd.collada+xml"),
        "stl" => Some("model/stl"),
        "glb" => Some("model/gltf-binary"),
        "obj" => Some("model/obj"),
        _ => None,
    }
}

/// Where the mesh `filename` of a URDF in `urdf_dir` lives: relative to the
/// URDF, or a `file://` path; a `package://` or other URL is not resolved.
fn mesh_path(urdf_dir: &Path, filename: &str) -> Result<PathBuf, String> {
    if let Some(path) = filename.strip_prefix("file://") {
        return Ok(PathBuf::from(path));
    }
    if filename.contains("://") {
        return Err("only paths relative to the URDF and file:// are read \
                    (give the mesh a path relative to the URDF)"
            .into());
    }
    Ok(urdf_dir.join(filename))
}

/// The view's models of the URDF visuals `visuals` of a URDF in
/// `urdf_dir`, and a line for each one left out. Each mesh file is read
/// once.
fn read_models(urdf_dir: &Path, visuals: &[LinkVisual]) -> (Vec<ViewModel>, Vec<String>) {
    let mut files: HashMap<PathBuf, Result<MeshData, String>> = HashMap::new();
    let mut models = Vec::with_capacity(visuals.len());
    let mut warnings = Vec::new();
    for visual in visuals {
        let VisualShape::Mesh { filename, .. } = &visual.shape else {
            models.push(ViewModel {
                visual: visual.clone(),
                mesh: None,
            });
            continue;
        };
        let read = mesh_path(urdf_dir, filename).and_then(|path| {
            files
                .entry(path.clone())
                .or_insert_with(|| read_mesh(&path, filename))
                .clone()
        });
        match read {
            Ok(mesh) => models.push(ViewModel {
                visual: visual.clone(),
                mesh: Some(mesh),
            }),
            Err(why) => warnings.push(format!(
                "link {:?}: mesh {filename:?} not drawn: {why}",
                visual.link
            )),
        }
    }
    (models, warnings)
}

fn read_mesh(path: &Path, filename: &str) -> Result<MeshData, String> {
    let media_type =
        mesh_media_type(filename).ok_or("Foxglove embeds .dae, .stl, .glb and .obj meshes only")?;
    let size = std::fs::metadata(path)
        .map_err(|e| format!("{}: {e}", path.display()))?
        .len();
    if size > MAX_MESH_BYTES {
        return Err(format!(
            "{}: {size} bytes, more than the {MAX_MESH_BYTES} a recording embeds",
            path.display()
        ));
    }
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(MeshData {
        media_type,
        bytes: bytes.into(),
    })
}

fn revolute_z(origin: Isometry3<f64>) -> ChainJoint {
    ChainJoint {
        kind: JointKind::Revolute,
        origin,
        axis: Vector3::z_axis(),
    }
}

fn along_x(length_m: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(length_m, 0.0, 0.0),
        UnitQuaternion::identity(),
    )
}

/// Instant `i` of [`PATH_POINTS`] over `duration_s` (s).
fn sample_time_s(duration_s: f64, i: usize) -> f64 {
    duration_s * i as f64 / (PATH_POINTS - 1) as f64
}

impl ArmView {
    /// The SCARA of `config/scara.urdf`: base → link1 (q1 about z) → link2
    /// (l1 along x, q2 about z) → tip (l2 along x), and its planar path at
    /// z = 0.
    pub fn scara(arm: &ScaraParams, path: &AnyPath) -> Self {
        let duration = path.duration_s();
        let path_m = (0..PATH_POINTS)
            .map(|i| {
                let p = path.sample(sample_time_s(duration, i)).position;
                [p[0], p[1], 0.0]
            })
            .collect();
        Self {
            base_frame: BASE_FRAME.into(),
            joints: vec![
                ViewJoint {
                    parent_frame: BASE_FRAME.into(),
                    child_frame: LINK1_FRAME.into(),
                    joint: revolute_z(Isometry3::identity()),
                },
                ViewJoint {
                    parent_frame: LINK1_FRAME.into(),
                    child_frame: LINK2_FRAME.into(),
                    joint: revolute_z(along_x(arm.l1_m)),
                },
            ],
            tip: Some(TipFrame {
                parent_frame: LINK2_FRAME.into(),
                child_frame: TIP_FRAME.into(),
                placement: along_x(arm.l2_m),
            }),
            path_m,
            models: Vec::new(),
            model_warnings: Vec::new(),
        }
    }

    /// The view of a SCARA scenario: its true arm and its path.
    pub fn of_scara(scenario: &Scenario) -> Self {
        Self::scara(scenario.true_model.params(), &scenario.path)
    }

    /// The view of a URDF arm scenario: frames named after the URDF's links
    /// (base link, each joint's link, the tip link), the tip path (for a
    /// joint-space path, the tip of the joint path), and the URDF's visuals
    /// with their mesh files (a visual whose file cannot be embedded is
    /// left out with a line in [`ArmView::model_warnings`]).
    pub fn of_arm(scenario: &ArmScenario) -> Result<Self, RecordError> {
        let arm = &scenario.arm;
        let mut parent = arm.base_link.clone();
        let mut joints = Vec::with_capacity(arm.joints.len());
        for j in &arm.joints {
            joints.push(ViewJoint {
                parent_frame: parent.clone(),
                child_frame: j.link.clone(),
                joint: j.joint,
            });
            parent = j.link.clone();
        }
        let tip = (arm.tip_link != parent).then(|| TipFrame {
            parent_frame: parent,
            child_frame: arm.tip_link.clone(),
            placement: arm.tip,
        });
        let bad = |e: pointwise_core::settings::SettingsError| RecordError::Scenario(e.to_string());
        let path_m = dispatch(scenario, TipPathPoints)
            .map_err(bad)?
            .map_err(bad)?;
        let urdf_dir = scenario.urdf_path.parent().unwrap_or(Path::new("."));
        let (models, model_warnings) = read_models(urdf_dir, &arm.visuals);
        Ok(Self {
            base_frame: arm.base_link.clone(),
            joints,
            tip,
            path_m,
            models,
            model_warnings,
        })
    }

    /// Pose of every frame in its parent at joint positions `q` (rad, m),
    /// in [`ArmView::frames`] order: each joint's placement times its motion,
    /// then the tip's placement. A missing or non-finite entry of `q` moves
    /// nothing (identity motion), so a bad state cannot make the scene
    /// unreadable.
    pub fn frame_poses<'a>(&'a self, q: &'a [f64]) -> impl Iterator<Item = Isometry3<f64>> + 'a {
        let moving = self.joints.iter().enumerate().map(move |(i, j)| {
            let qi = q.get(i).copied().filter(|v| v.is_finite()).unwrap_or(0.0);
            j.joint.pose(qi)
        });
        moving.chain(self.tip.iter().map(|t| t.placement))
    }

    /// `(parent, child)` frame names, base to tip: one per joint, then the
    /// tip's.
    pub fn frames(&self) -> impl Iterator<Item = (&str, &str)> + '_ {
        self.joints
            .iter()
            .map(|j| (j.parent_frame.as_str(), j.child_frame.as_str()))
            .chain(
                self.tip
                    .iter()
                    .map(|t| (t.parent_frame.as_str(), t.child_frame.as_str())),
            )
    }

    /// The fixed offset from each frame's origin to the next frame's origin,
    /// in that frame (m): what the scene draws as the link. One per frame
    /// that has a successor: the base and every link but the last when there
    /// is no tip frame.
    pub fn link_segments(&self) -> impl Iterator<Item = (&str, Vector3<f64>)> + '_ {
        let offsets = self
            .joints
            .iter()
            .map(|j| j.joint.origin.translation.vector)
            .chain(self.tip.iter().map(|t| t.placement.translation.vector));
        self.frames().map(|(parent, _)| parent).zip(offsets)
    }
}

/// Samples the tip path of a scenario with N joints.
struct TipPathPoints;

impl WithJointCount for TipPathPoints {
    type Output = Result<Vec<[f64; 3]>, pointwise_core::settings::SettingsError>;
    fn run<const N: usize>(self, scenario: &ArmScenario) -> Self::Output
    where
        Joints<N>: SupportedJoints<N>,
    {
        let path = scenario.path::<N>()?;
        let chain = scenario.true_chain::<N>()?;
        let duration = path.duration_s();
        Ok((0..PATH_POINTS)
            .map(|i| {
                let t = sample_time_s(duration, i);
                let p = match (&path, path.point(t)) {
                    (_, Some(s)) => s.position,
                    (ArmPath::Joint(joint), None) => {
                        let q: JointVector<N> = joint.sample(t).position;
                        chain.tip_position(&q)
                    }
                    // Only a joint path has no tip sample.
                    (_, None) => Vector3::zeros(),
                };
                [p.x, p.y, p.z]
            })
            .collect())
    }
}

/// The robot a recording is of, from either scenario format: its name, its
/// transport, its scenario as TOML (for the run metadata) and its view.
#[derive(Debug, Clone)]
pub struct RecordTarget {
    /// `[robot] name`.
    pub robot: String,
    /// `[ipc]`: prefix and clock.
    pub ipc: IpcConfig,
    /// The scenario as TOML (an arm's URDF by absolute path); `None` when it
    /// does not serialise.
    pub config_toml: Option<String>,
    /// What the robot looks like.
    pub view: ArmView,
}

impl RecordTarget {
    /// Reads the scenario at `path` (an arm scenario when its `[robot]` has
    /// `urdf`, else the SCARA format), or the paper's SCARA for `None`.
    pub fn load(path: Option<&Path>) -> Result<Self, RecordError> {
        let scenario = |e: ConfigError| RecordError::Scenario(e.to_string());
        match path {
            Some(p) if is_arm_file(p) => Self::arm(ArmScenario::load(p).map_err(scenario)?),
            Some(p) => Self::scara(Config::load(p).map_err(scenario)?),
            None => Self::scara(Config::default()),
        }
    }

    /// A SCARA scenario.
    pub fn scara(config: Config) -> Result<Self, RecordError> {
        let scenario =
            Scenario::new(config.clone()).map_err(|e| RecordError::Scenario(e.to_string()))?;
        Ok(Self {
            robot: config.robot.name.clone(),
            ipc: config.ipc.clone(),
            config_toml: toml::to_string(&config).ok(),
            view: ArmView::of_scara(&scenario),
        })
    }

    /// A URDF arm scenario.
    pub fn arm(scenario: ArmScenario) -> Result<Self, RecordError> {
        let view = ArmView::of_arm(&scenario)?;
        let mut config = scenario.config.clone();
        config.robot.urdf =
            std::fs::canonicalize(&scenario.urdf_path).unwrap_or(scenario.urdf_path.clone());
        Ok(Self {
            robot: config.robot.name.clone(),
            ipc: config.ipc.clone(),
            config_toml: toml::to_string(&config).ok(),
            view,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::frame_transforms;
    use pointwise_driver::config::arm::{ArmPathConfig, ArmTaskName};
    use std::path::PathBuf;

    fn panda_file() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/panda.toml")
    }

    fn panda() -> ArmScenario {
        ArmScenario::load(&panda_file()).unwrap()
    }

    #[test]
    fn the_panda_view_embeds_its_meshes_once_per_file_and_the_scene_draws_no_boxes() {
        let view = ArmView::of_arm(&panda()).unwrap();
        assert!(view.model_warnings.is_empty(), "{:?}", view.model_warnings);
        assert_eq!(view.models.len(), 11);
        let frames: Vec<&str> = view.frames().map(|(_, child)| child).collect();
        for m in &view.models {
            let mesh = m.mesh.as_ref().unwrap();
            assert_eq!(mesh.media_type, "model/vnd.collada+xml");
            assert!(m.visual.frame == view.base_frame || frames.contains(&m.visual.frame.as_str()));
        }
        let file = |name: &str| {
            std::fs::read(
                Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("../../config/robots/panda/meshes/visual")
                    .join(name),
            )
            .unwrap()
        };
        let mesh = |link: &str| {
            let m = view.models.iter().find(|m| m.visual.link == link).unwrap();
            m.mesh.clone().unwrap().bytes
        };
        assert_eq!(mesh("panda_link3"), file("link3.dae"));
        // The two fingers share one file's bytes (one read, no copy).
        let (left, right) = (mesh("panda_leftfinger"), mesh("panda_rightfinger"));
        assert_eq!(left, file("finger.dae"));
        assert_eq!(left.as_ptr(), right.as_ptr());

        let model = crate::scene::model(&view, 3).unwrap();
        assert_eq!(model.entities.len(), 11);
        assert_eq!(model.entities[0].id, "panda_link0/visual0");
        let scene = crate::scene::scene(&view, 3);
        assert!(scene.entities.iter().all(|e| e.cubes.is_empty()));
        assert_eq!(scene.entities.len(), 1, "the path only");
    }

    #[test]
    fn a_mesh_that_cannot_be_embedded_is_one_warning_and_the_rest_is_drawn() {
        let visual = |link: &str, filename: &str| LinkVisual {
            link: link.into(),
            frame: "base".into(),
            pose: Isometry3::identity(),
            shape: VisualShape::Mesh {
                filename: filename.into(),
                scale: [1.0; 3],
            },
        };
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/robots/panda");
        let visuals = [
            visual("a", "package://franka_description/meshes/visual/link0.dae"),
            visual("b", "meshes/visual/missing.dae"),
            visual("c", "LICENSE"),
            visual("d", "meshes/visual/link1.dae"),
            LinkVisual {
                shape: VisualShape::Sphere { radius_m: 0.1 },
                ..visual("e", "")
            },
        ];
        let (models, warnings) = read_models(&dir, &visuals);
        let drawn: Vec<&str> = models.iter().map(|m| m.visual.link.as_str()).collect();
        assert_eq!(drawn, ["d", "e"]);
        assert!(models[1].mesh.is_none());
        assert_eq!(warnings.len(), 3, "{warnings:?}");
        assert!(
            warnings[0].contains("relative to the URDF"),
            "{}",
            warnings[0]
        );
        assert!(warnings[1].contains("missing.dae"), "{}", warnings[1]);
        assert!(
            warnings[2].contains(".dae, .stl, .glb and .obj"),
            "{}",
            warnings[2]
        );
        // file:// is a path.
        let absolute = format!("file://{}", dir.join("meshes/visual/link1.dae").display());
        let (models, warnings) = read_models(Path::new("/nonexistent"), &[visual("f", &absolute)]);
        assert!(warnings.is_empty() && models.len() == 1, "{warnings:?}");
    }

    #[test]
    fn the_scara_has_no_model_and_keeps_its_boxes() {
        let view =
            ArmView::of_scara(&pointwise_driver::config::Scenario::new(Config::default()).unwrap());
        assert!(view.models.is_empty());
        assert!(crate::scene::model(&view, 0).is_none());
    }

    /// The base → tip pose the transforms compose to, by frame name.
    fn composed(t: &foxglove::messages::FrameTransforms, base: &str, tip: &str) -> Isometry3<f64> {
        let mut pose = Isometry3::identity();
        let mut frame = base.to_string();
        while frame != tip {
            let f = t
                .transforms
                .iter()
                .find(|f| f.parent_frame_id == frame)
                .unwrap_or_else(|| panic!("no frame on {frame}"));
            let (d, r) = (f.translation.unwrap(), f.rotation.unwrap());
            pose *= Isometry3::from_parts(
                Translation3::new(d.x, d.y, d.z),
                UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(r.w, r.x, r.y, r.z)),
            );
            frame = f.child_frame_id.clone();
        }
        pose
    }

    #[test]
    fn the_panda_frames_are_its_urdf_links_and_compose_to_the_chain_tip() {
        let s = panda();
        let view = ArmView::of_arm(&s).unwrap();
        let names: Vec<_> = view.frames().collect();
        assert_eq!(names.len(), 8);
        assert_eq!(names[0], ("panda_link0", "panda_link1"));
        assert_eq!(names[6], ("panda_link6", "panda_link7"));
        assert_eq!(names[7], ("panda_link7", "panda_hand_tcp"));
        let chain = s.true_chain::<7>().unwrap();
        for k in 0..20 {
            let q: [f64; 7] = std::array::from_fn(|i| ((k * 7 + i) as f64 * 0.37).sin() * 2.5);
            let t = frame_transforms(&view, &q, 3);
            let pose = composed(&t, "panda_link0", "panda_hand_tcp");
            let want = chain.tip_pose(&JointVector::<7>::from_fn(|i, _| q[i]));
            assert!(
                (pose.translation.vector - want.translation.vector).norm() < 1e-12,
                "{q:?}"
            );
            assert!(pose.rotation.angle_to(&want.rotation) < 1e-9, "{q:?}");
        }
    }

    #[test]
    fn a_tip_path_starts_at_the_start_tip_and_a_joint_path_is_drawn_by_its_tip() {
        let s = panda();
        let chain = s.true_chain::<7>().unwrap();
        let start = chain.tip_position(&s.initial_state::<7>().unwrap().q);
        let view = ArmView::of_arm(&s).unwrap();
        assert_eq!(view.path_m.len(), PATH_POINTS);
        let first = Vector3::from(view.path_m[0]);
        assert!((first - start).norm() < 1e-12, "{first} vs {start}");
        // Two laps of a circle: it ends where it began, and leaves the start.
        let last = Vector3::from(view.path_m[PATH_POINTS - 1]);
        assert!((last - start).norm() < 1e-9);
        assert!(view
            .path_m
            .iter()
            .any(|p| (Vector3::from(*p) - start).norm() > 0.15));

        let mut config = s.config.clone();
        let end: Vec<f64> = s.start_q.iter().map(|q| q + 0.3).collect();
        config.task.kind = ArmTaskName::Joint;
        config.posture = None;
        config.path = ArmPathConfig::JointQuintic {
            end_rad: end.clone(),
            duration_s: 1.0,
        };
        let moved = ArmScenario::new(config, panda_file().parent().unwrap()).unwrap();
        let view = ArmView::of_arm(&moved).unwrap();
        let tip_at = |q: &[f64]| chain.tip_position(&JointVector::<7>::from_fn(|i, _| q[i]));
        assert!((Vector3::from(view.path_m[0]) - start).norm() < 1e-12);
        assert!((Vector3::from(view.path_m[PATH_POINTS - 1]) - tip_at(&end)).norm() < 1e-12);
    }

    #[test]
    fn the_target_reads_either_format_and_names_the_urdf_by_absolute_path() {
        let arm = RecordTarget::load(Some(&panda_file())).unwrap();
        assert_eq!(arm.robot, "panda");
        assert_eq!(arm.view.joints.len(), 7);
        let toml = arm.config_toml.unwrap();
        let urdf = std::fs::canonicalize(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/robots/panda/panda.urdf"),
        )
        .unwrap();
        assert!(toml.contains(&urdf.display().to_string()), "{toml}");
        let scara = RecordTarget::load(None).unwrap();
        assert_eq!(scara.view.base_frame, BASE_FRAME);
        assert_eq!(scara.view.joints.len(), 2);
        let err = RecordTarget::load(Some(Path::new("/nonexistent/x.toml"))).unwrap_err();
        assert!(err.to_string().contains("x.toml"), "{err}");
    }
}
