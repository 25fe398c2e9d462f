//! Scene registries: robots with capability sets, the pickup and final stations, the task object,
//! the skill vocabulary, every alias, and the (opaque) scene geometry.
//!
//! The three paper scenes live in `core/data/registry/*.json` (generated from their scene files in
//! `core/data/scenes/`, docs/SCENES.md) and are embedded at compile time, so the core never reads
//! files. Further scenes are registered at run time from their registry JSON
//! ([`Registry::register`], `_core.register_scene`); from then on every name-keyed entry point
//! ([`Registry::get`], `registry_json`, plan validation) serves them like the built-ins. Each scene
//! is parsed once and kept for the life of the process. Alias lookup goes through
//! [`normalize_name`] (lowercase, trim, spaces/hyphens → underscores), so `"Kitchen Counter"`,
//! `"kitchen-counter"` and `"kitchen_counter"` resolve alike.
use std::collections::HashMap;
use std::sync::{OnceLock, PoisonError, RwLock};

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::error::{Error, Result};

/// Scene names in their canonical order.
pub const SCENES: [&str; 3] = ["home", "supermarket", "hospital"];

/// Registry data format understood by this loader.
pub const REGISTRY_SCHEMA_VERSION: u32 = 1;

/// Longest name a registered scene may have.
pub const SCENE_NAME_MAX_LEN: usize = 64;

/// Scenes registered at run time, in registration order. Entries are never removed or replaced
/// (callers cache by name), so handing out `&'static` references is sound.
static REGISTERED: RwLock<Vec<&'static Registry>> = RwLock::new(Vec::new());

const SCENE_SOURCES: [(&str, &str); 3] = [
    ("home", include_str!("../data/registry/home.json")),
    ("supermarket", include_str!("../data/registry/supermarket.json")),
    ("hospital", include_str!("../data/registry/hospital.json")),
];
const SKILLS_SOURCE: &str = include_str!("../data/registry/skills.json");

/// What a station is for in the mission: `pickup` (g_p) or `final` (g_f).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StationKind {
    Pickup,
    Final,
}

impl StationKind {
    pub fn as_str(self) -> &'static str {
        match self {
            StationKind::Pickup => "pickup",
            StationKind::Final => "final",
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Robot {
    pub id: String,
    pub class: String,
    pub capabilities: Vec<String>,
    pub aliases: Vec<String>,
    /// Fields added by later data revisions travel through untouched.
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Station {
    pub id: String,
    pub aliases: Vec<String>,
    pub kind: StationKind,
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Object {
    pub id: String,
    pub kind: String,
    pub aliases: Vec<String>,
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Skill {
    pub id: String,
    pub aliases: Vec<String>,
    /// A repair may repeat a failed action of this skill (`repair.retry_not_allowed` otherwise):
    /// true for grasp, whose retry re-stages and re-aligns the arm to the observed object; false
    /// for the transport skills, whose route-shield transport would repeat the same motion.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub retry: bool,
}

#[derive(Deserialize)]
struct SkillsFile {
    schema_version: u32,
    skills: Vec<Skill>,
}

/// What a plan target resolves to.
#[derive(Debug, Clone, Copy)]
pub enum TargetRef<'a> {
    Station(&'a Station),
    Object(&'a Object),
}

impl<'a> TargetRef<'a> {
    pub fn id(&self) -> &'a str {
        match self {
            TargetRef::Station(s) => &s.id,
            TargetRef::Object(o) => &o.id,
        }
    }
    /// `pickup`, `final` or `object` — the role words used in messages.
    pub fn kind_str(&self) -> &'static str {
        match self {
            TargetRef::Station(s) => s.kind.as_str(),
            TargetRef::Object(_) => "object",
        }
    }
    pub fn station_kind(&self) -> Option<StationKind> {
        match self {
            TargetRef::Station(s) => Some(s.kind),
            TargetRef::Object(_) => None,
        }
    }
}

/// One scene's registry (scene data + the shared skill vocabulary).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Registry {
    pub schema_version: u32,
    pub scene: String,
    pub robots: Vec<Robot>,
    pub stations: Vec<Station>,
    pub objects: Vec<Object>,
    /// Filled from `skills.json`; absent in the per-scene files.
    #[serde(default)]
    pub skills: Vec<Skill>,
    /// Scene geometry and routes, owned by the simulation assets; opaque to the core.
    #[serde(default)]
    pub geometry: Value,
    #[serde(flatten)]
    pub extra: Map<String, Value>,
    #[serde(skip)]
    index: Index,
}

/// Normalized alias → position, one map per namespace.
#[derive(Debug, Clone, Default)]
struct Index {
    robots: HashMap<String, usize>,
    skills: HashMap<String, usize>,
    /// Targets share one namespace: stations then objects (`Err(i)` = object i).
    targets: HashMap<String, std::result::Result<usize, usize>>,
}

/// Lowercase, trim, and turn runs of spaces, hyphens and underscores into one underscore.
pub fn normalize_name(raw: &str) -> String {
    let mut out = String::with_capacity(raw.len());
    let mut pending_sep = false;
    for ch in raw.trim().chars() {
        if ch.is_whitespace() || ch == '-' || ch == '_' {
            pending_sep = true;
            continue;
        }
        if pending_sep && !out.is_empty() {
            out.push('_');
        }
        pending_sep = false;
        out.extend(ch.to_lowercase());
    }
    out
}

fn insert_alias<V: Copy + std::fmt::Debug>(
    map: &mut HashMap<String, V>,
    scene: &str,
    namespace: &str,
    alias: &str,
    value: V,
) -> Result<()> {
    let key = normalize_name(alias);
    if key.is_empty() {
        return Err(Error::Registry(format!("scene {scene}: empty {namespace} alias {alias:?}")));
    }
    if let Some(prev) = map.insert(key.clone(), value) {
        if format!("{prev:?}") != format!("{value:?}") {
            return Err(Error::Registry(format!(
                "scene {scene}: {namespace} alias {key:?} names two different entries"
            )));
        }
    }
    Ok(())
}

impl Registry {
    /// Parse one scene file plus the skill file and build the alias index.
    pub fn from_json(scene_json: &str, skills_json: &str) -> Result<Registry> {
        let mut reg: Registry = serde_json::from_str(scene_json)
            .map_err(|e| Error::Registry(format!("scene file does not match the registry format: {e}")))?;
        let skills: SkillsFile = serde_json::from_str(skills_json)
            .map_err(|e| Error::Registry(format!("skills file does not match the registry format: {e}")))?;
        for (what, v) in [("scene", reg.schema_version), ("skills", skills.schema_version)] {
            if v != REGISTRY_SCHEMA_VERSION {
                return Err(Error::Registry(format!(
                    "{what} file of scene {}: expected schema_version {REGISTRY_SCHEMA_VERSION}, found {v}",
                    reg.scene
                )));
            }
        }
        reg.skills = skills.skills;
        reg.build_index()?;
        Ok(reg)
    }

    fn build_index(&mut self) -> Result<()> {
        let scene = self.scene.clone();
        let mut ix = Index::default();
        for (i, s) in self.skills.iter().enumerate() {
            insert_alias(&mut ix.skills, &scene, "skill", &s.id, i)?;
            for a in &s.aliases {
                insert_alias(&mut ix.skills, &scene, "skill", a, i)?;
            }
        }
        for (i, r) in self.robots.iter().enumerate() {
            insert_alias(&mut ix.robots, &scene, "robot", &r.id, i)?;
            for a in &r.aliases {
                insert_alias(&mut ix.robots, &scene, "robot", a, i)?;
            }
            for c in &r.capabilities {
                if !ix.skills.contains_key(c) {
                    return Err(Error::Registry(format!(
                        "scene {scene}: robot {} lists capability {c:?}, which is not a registered skill",
                        r.id
                    )));
                }
            }
        }
        for (i, s) in self.stations.iter().enumerate() {
            insert_alias(&mut ix.targets, &scene, "target", &s.id, Ok(i))?;
            for a in &s.aliases {
                insert_alias(&mut ix.targets, &scene, "target", a, Ok(i))?;
            }
        }
        for (i, o) in self.objects.iter().enumerate() {
            insert_alias(&mut ix.targets, &scene, "target", &o.id, Err(i))?;
            for a in &o.aliases {
                insert_alias(&mut ix.targets, &scene, "target", a, Err(i))?;
            }
        }
        for kind in [StationKind::Pickup, StationKind::Final] {
            let n = self.stations.iter().filter(|s| s.kind == kind).count();
            if n != 1 {
                return Err(Error::Registry(format!(
                    "scene {scene}: expected exactly one {} station, found {n}",
                    kind.as_str()
                )));
            }
        }
        if self.objects.is_empty() {
            return Err(Error::Registry(format!("scene {scene}: no task object registered")));
        }
        self.index = ix;
        Ok(())
    }

    /// The registry of a scene, built-in or registered; unknown names give an error listing the
    /// valid ones.
    pub fn get(scene: &str) -> Result<&'static Registry> {
        static CACHE: OnceLock<Vec<std::result::Result<Registry, String>>> = OnceLock::new();
        let key = normalize_name(scene);
        if let Some(pos) = SCENE_SOURCES.iter().position(|(name, _)| *name == key) {
            let all = CACHE.get_or_init(|| {
                SCENE_SOURCES
                    .iter()
                    .map(|(_, src)| Registry::from_json(src, SKILLS_SOURCE).map_err(|e| e.to_string()))
                    .collect()
            });
            return all[pos].as_ref().map_err(|e| Error::Registry(e.clone()));
        }
        let registered = REGISTERED.read().unwrap_or_else(PoisonError::into_inner);
        if let Some(reg) = registered.iter().find(|r| r.scene == key) {
            return Ok(reg);
        }
        let mut valid: Vec<&str> = SCENES.to_vec();
        valid.extend(registered.iter().map(|r| r.scene.as_str()));
        Err(Error::Registry(format!("unknown scene {scene:?}; valid scenes: {}", valid.join(", "))))
    }

    /// Register a scene from its full registry JSON (the per-scene format of
    /// `core/data/registry/*.json`, `geometry` included; the skill vocabulary is the built-in
    /// one) and return it. The scene's name (`scene`) must be a lowercase identifier
    /// (`[a-z][a-z0-9_]*`, at most [`SCENE_NAME_MAX_LEN`] bytes, single underscores) that is not
    /// a built-in scene, and the registry must accept the scripted reference plan of both
    /// schedules. Registering the same content under the same name again returns the first
    /// registration; different content under a registered name is an error, since whatever has
    /// run under that name would otherwise change meaning.
    pub fn register(scene_json: &str) -> Result<&'static Registry> {
        let reg = Registry::from_json(scene_json, SKILLS_SOURCE)?;
        check_scene_name(&reg.scene)?;
        if SCENES.contains(&reg.scene.as_str()) {
            return Err(Error::Registry(format!(
                "scene: {:?} is a built-in scene; a registered scene needs another name (built-ins: {})",
                reg.scene,
                SCENES.join(", ")
            )));
        }
        for schedule in crate::plan::Schedule::ALL {
            let plan = crate::plan::scripted_plan(&reg, schedule).to_json();
            let out = crate::validate::check_text(&plan, &reg, schedule);
            if !out.accepted {
                let why: Vec<String> = out.errors.iter().map(|v| format!("[{}] {}", v.rule, v.message)).collect();
                return Err(Error::Registry(format!(
                    "scene {}: the scripted {} plan is rejected by this registry: {}",
                    reg.scene,
                    schedule.as_str(),
                    why.join("; ")
                )));
            }
        }
        let mut registered = REGISTERED.write().unwrap_or_else(PoisonError::into_inner);
        if let Some(prev) = registered.iter().find(|r| r.scene == reg.scene) {
            let same = serde_json::to_value(*prev).ok() == serde_json::to_value(&reg).ok();
            if same {
                return Ok(prev);
            }
            return Err(Error::Registry(format!(
                "scene: {:?} is already registered with different content; a registered scene cannot \
                 be replaced in a running process (give the new one another name)",
                reg.scene
            )));
        }
        let leaked: &'static Registry = Box::leak(Box::new(reg));
        registered.push(leaked);
        Ok(leaked)
    }

    /// Names of the scenes registered at run time, in registration order.
    pub fn registered() -> Vec<String> {
        REGISTERED.read().unwrap_or_else(PoisonError::into_inner).iter().map(|r| r.scene.clone()).collect()
    }

    pub fn robot(&self, name: &str) -> Option<&Robot> {
        self.index.robots.get(&normalize_name(name)).map(|&i| &self.robots[i])
    }

    pub fn skill(&self, name: &str) -> Option<&Skill> {
        self.index.skills.get(&normalize_name(name)).map(|&i| &self.skills[i])
    }

    pub fn target(&self, name: &str) -> Option<TargetRef<'_>> {
        self.index.targets.get(&normalize_name(name)).map(|r| match *r {
            Ok(i) => TargetRef::Station(&self.stations[i]),
            Err(i) => TargetRef::Object(&self.objects[i]),
        })
    }

    /// The one station of a kind (guaranteed by the loader).
    pub fn station(&self, kind: StationKind) -> &Station {
        self.stations
            .iter()
            .find(|s| s.kind == kind)
            .expect("registry loader guarantees one station per kind")
    }

    /// The task object (the first registered object).
    pub fn object(&self) -> &Object {
        &self.objects[0]
    }

    pub fn has_capability(&self, robot: &Robot, skill: &str) -> bool {
        robot.capabilities.iter().any(|c| c == skill)
    }

    /// The full registry as JSON (scene data, skills, geometry passed through unchanged).
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string(self).map_err(|e| Error::Registry(format!("cannot serialize registry: {e}")))
    }
}

/// `registry_json(scene)` of the Python API.
pub fn registry_json(scene: &str) -> Result<String> {
    Registry::get(scene)?.to_json()
}

/// `register_scene(registry_json)` of the Python API: the registered scene's name.
pub fn register_scene(scene_json: &str) -> Result<String> {
    Ok(Registry::register(scene_json)?.scene.clone())
}

/// A registered scene's name: `[a-z][a-z0-9_]*`, no doubled or trailing underscore, at most
/// [`SCENE_NAME_MAX_LEN`] bytes (it becomes part of episode ids and file names).
pub fn check_scene_name(name: &str) -> Result<()> {
    let ok = !name.is_empty()
        && name.len() <= SCENE_NAME_MAX_LEN
        && name.starts_with(|c: char| c.is_ascii_lowercase())
        && name.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        && normalize_name(name) == name;
    if ok {
        Ok(())
    } else {
        Err(Error::Registry(format!(
            "scene: expected a lowercase identifier ([a-z][a-z0-9_]*, single underscores, at most \
             {SCENE_NAME_MAX_LEN} bytes), found {name:?}"
        )))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests: a failed unwrap is the failure report
mod tests {
    use super::*;

    #[test]
    fn all_scenes_load() {
        for s in SCENES {
            let r = Registry::get(s).expect("scene loads");
            assert_eq!(r.scene, s);
            assert_eq!(r.skills.len(), 4);
            assert_eq!(r.station(StationKind::Pickup).kind, StationKind::Pickup);
        }
    }

    #[test]
    fn unknown_scene_lists_valid_names() {
        let e = Registry::get("moon_base").unwrap_err();
        let m = e.to_string();
        assert!(matches!(e, Error::Registry(_)));
        for s in SCENES {
            assert!(m.contains(s), "{m}");
        }
    }

    #[test]
    fn normalization_of_aliases() {
        assert_eq!(normalize_name("  Kitchen - Counter "), "kitchen_counter");
        assert_eq!(normalize_name("Unitree GO2"), "unitree_go2");
        let r = Registry::get("home").unwrap();
        assert_eq!(r.robot("Unitree-Go2").unwrap().id, "guider");
        assert_eq!(r.skill("Move To").unwrap().id, "move");
        assert_eq!(r.target("Coffee Cup").unwrap().id(), "handled_cup");
        assert_eq!(r.target("sofa").unwrap().kind_str(), "final");
        assert!(r.target("bedroom").is_none());
    }

    #[test]
    fn capabilities() {
        let r = Registry::get("hospital").unwrap();
        let g = r.robot("guider").unwrap();
        let f = r.robot("fetcher").unwrap();
        assert!(r.has_capability(g, "navigate"));
        assert!(!r.has_capability(g, "grasp"));
        assert!(r.has_capability(f, "carry"));
        assert!(!r.has_capability(f, "navigate"));
    }

    #[test]
    fn geometry_passes_through() {
        let scene = include_str!("../data/registry/home.json");
        let mut v: Value = serde_json::from_str(scene).unwrap();
        v["geometry"] = serde_json::json!({"routes": {"guider.start_final": [[0.0, 1.5]]}});
        v["future_field"] = serde_json::json!(7);
        let r = Registry::from_json(&v.to_string(), SKILLS_SOURCE).unwrap();
        let out: Value = serde_json::from_str(&r.to_json().unwrap()).unwrap();
        assert_eq!(out["geometry"], v["geometry"]);
        assert_eq!(out["future_field"], 7);
    }

    #[test]
    fn conflicting_alias_is_rejected() {
        let scene = include_str!("../data/registry/home.json");
        let mut v: Value = serde_json::from_str(scene).unwrap();
        v["stations"][1]["aliases"].as_array_mut().unwrap().push("counter".into());
        let e = Registry::from_json(&v.to_string(), SKILLS_SOURCE).unwrap_err();
        assert!(e.to_string().contains("counter"), "{e}");
    }
    fn renamed_home(name: &str) -> Value {
        let mut v: Value = serde_json::from_str(include_str!("../data/registry/home.json")).unwrap();
        v["scene"] = name.into();
        v
    }

    #[test]
    fn registered_scene_is_served_by_name() {
        let v = renamed_home("test_flat");
        let r = Registry::register(&v.to_string()).unwrap();
        assert_eq!(r.scene, "test_flat");
        assert!(std::ptr::eq(r, Registry::get("Test Flat").unwrap()));
        assert!(Registry::registered().contains(&"test_flat".to_string()));
        let out: Value = serde_json::from_str(&registry_json("test_flat").unwrap()).unwrap();
        assert_eq!(out["geometry"], v["geometry"]);
        // the same content again is the same registration
        assert!(std::ptr::eq(r, Registry::register(&v.to_string()).unwrap()));
        // the unknown-scene message lists it beside the built-ins
        let m = Registry::get("moon_base_2").unwrap_err().to_string();
        assert!(m.contains("test_flat") && m.contains("home"), "{m}");
    }

    #[test]
    fn registered_scene_cannot_change() {
        let mut v = renamed_home("test_changing");
        Registry::register(&v.to_string()).unwrap();
        v["stations"][0]["aliases"].as_array_mut().unwrap().push("worktop".into());
        let e = Registry::register(&v.to_string()).unwrap_err();
        assert!(matches!(e, Error::Registry(_)));
        assert!(e.to_string().contains("already registered"), "{e}");
        assert!(Registry::get("test_changing").unwrap().target("worktop").is_none());
    }

    #[test]
    fn registration_refuses_builtin_and_bad_names() {
        let e = Registry::register(&renamed_home("home").to_string()).unwrap_err();
        assert!(e.to_string().contains("built-in"), "{e}");
        for bad in ["", "Office", "my-office", "2office", "office_", "a__b", &"x".repeat(65)] {
            let e = Registry::register(&renamed_home(bad).to_string()).unwrap_err();
            assert!(e.to_string().contains("lowercase identifier"), "{bad:?}: {e}");
        }
        assert!(!Registry::registered().iter().any(|n| n == "my-office" || n == "home"));
    }

    #[test]
    fn registration_needs_a_registry_that_accepts_the_scripted_plans() {
        let mut v = renamed_home("test_no_navigate");
        v["robots"][0]["capabilities"] = serde_json::json!(["move"]);
        let e = Registry::register(&v.to_string()).unwrap_err();
        assert!(e.to_string().contains("scripted parallel plan"), "{e}");
        assert!(Registry::get("test_no_navigate").is_err());
    }
}
