//! Run-record types of paper §4.4 (one JSON line per episode in `runs/NAME/records.jsonl`),
//! exactly the layout of docs/ARCHITECTURE.md "Run record", schema version [`SCHEMA_VERSION`].
//!
//! [`check_record`] parses a record strictly (every field required — nullable fields must be
//! written as `null`, no unknown fields, no non-finite numbers, the right schema version) and
//! returns its canonical JSON. Free-form sections (`perturbation`, `config.*`) stay JSON objects.
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::{Map, Value};

use crate::error::{Error, Result, Violation};
use crate::plan::{parse_json_document, Plan, Schedule};

/// The record layout this code writes and reads.
pub const SCHEMA_VERSION: u32 = 1;

/// A nullable field that must still be present (serde would otherwise default a missing
/// `Option` to `None`).
fn nullable<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> std::result::Result<Option<T>, D::Error> {
    Option::<T>::deserialize(d)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Provenance {
    Scripted,
    Online,
}

/// Runtime state of an action (paper Eq. action_state).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ActionState {
    Pending,
    Running,
    Succeeded,
    Failed,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AttemptOutcome {
    Accepted,
    Rejected,
    Truncated,
    Error,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValidationResult {
    pub accepted: bool,
    pub errors: Vec<Violation>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanSection {
    /// The plan text as answered, its first `MAX_PLAN_TEXT_BYTES` bytes when longer.
    #[serde(deserialize_with = "nullable")]
    pub raw: Option<String>,
    /// The full length of `raw` in bytes, present only when `raw` was cut to the limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub raw_bytes: Option<u64>,
    #[serde(deserialize_with = "nullable")]
    pub normalized: Option<Plan>,
    pub validation: ValidationResult,
    /// Nominal levels of the compiled plan; `null` (or `[]`) when the plan was rejected.
    #[serde(deserialize_with = "nullable")]
    pub levels: Option<Vec<Vec<String>>>,
    /// Online plans: whether the normalized plan equals the scripted one; `null` for scripted.
    #[serde(deserialize_with = "nullable")]
    pub agreement_with_scripted: Option<bool>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LlmAttempt {
    /// The answer's text (its first `MAX_PLAN_TEXT_BYTES` bytes when longer); `null` for a
    /// transport error, or where `raw_in_plan` says the text is the plan's (`plan.raw`).
    #[serde(deserialize_with = "nullable")]
    pub raw_response: Option<String>,
    /// The full length of the answer in bytes, present only when it was cut to the limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub raw_response_bytes: Option<u64>,
    /// True where the answer is the plan's text, stored once as `plan.raw`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub raw_in_plan: Option<bool>,
    pub latency_s: f64,
    #[serde(deserialize_with = "nullable")]
    pub prompt_tokens: Option<u64>,
    #[serde(deserialize_with = "nullable")]
    pub completion_tokens: Option<u64>,
    #[serde(deserialize_with = "nullable")]
    pub finish_reason: Option<String>,
    pub outcome: AttemptOutcome,
    pub errors: Vec<Violation>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LlmSection {
    pub model: String,
    pub endpoint: String,
    pub client: String,
    pub prompt: String,
    pub prompt_sha256: String,
    pub template_id: String,
    pub attempts: Vec<LlmAttempt>,
    pub fallback: bool,
    pub replay: bool,
    /// How the answers were constrained: "json_schema", "json_object" or "prompt" (what the
    /// OpenAI-compatible server accepted), "format" (Ollama), "grammar" (embedded), "none" (no
    /// schema sent); null when no request was answered; absent in older records.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub structured_output: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfigSection {
    pub gates: Map<String, Value>,
    pub controller: Map<String, Value>,
    pub sim: Map<String, Value>,
    /// The run's LLM plan source (api, endpoint, model, attempts, token budget, decoding), the
    /// same for every record of a run; absent in records written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub llm: Option<Map<String, Value>>,
    /// Multiplier of the paper's perturbation bounds (1 = the paper); absent in records written
    /// before it existed, which ran at 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub perturbation_scale: Option<f64>,
    /// How the batch was stepped: "event" (physics only in the manipulation windows) or "full";
    /// absent in records written before stepping modes existed, which stepped in full.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stepping: Option<String>,
    /// Scenes of the run loaded from scene files (name -> their files and the SHA-256 of the
    /// registry built from them, docs/SCENES.md); absent when every scene is a built-in one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenes: Option<Map<String, Value>>,
    /// The warp backend's solver, collider and buffer settings (Newton cap, tolerances, Jacobian
    /// layout, buffers, box-box collider, parking); absent for the CPU backend, which solves to
    /// the model's own options (`sim`), and in warp records written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver: Option<Map<String, Value>>,
    /// Repairs allowed per episode (`--replan K`; 0, the paper's protocol, ends an episode at its
    /// first failed gate); absent in records written before replanning existed, which ran with 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replan: Option<u32>,
    /// The seeded observation noise of the object pose a repair request reports (named in
    /// docs/SIM.md, "Repair feedback"); present where `replan` > 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observation: Option<Map<String, Value>>,
}

/// How the schedule of an episode run with `--schedule auto` was chosen: by its planner, from a
/// prompt that states the goal and not the schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleChoice {
    /// What the experiment asked for: always `"auto"`.
    pub requested: String,
    /// The schedule of the plan the planner gave (the record's `schedule`).
    pub chosen: Schedule,
    /// The scripted reference's choice: the schedule of smaller estimated makespan.
    pub reference: Schedule,
    /// Estimated makespan of each schedule from the registered route lengths (s).
    pub estimated_makespan_s: Map<String, Value>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionRecord {
    pub id: String,
    pub step: u32,
    pub robot: String,
    pub skill: String,
    pub target: String,
    pub state: ActionState,
    #[serde(deserialize_with = "nullable")]
    pub start_s: Option<f64>,
    #[serde(deserialize_with = "nullable")]
    pub end_s: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Terminal {
    pub b_visit: bool,
    pub b_pickup: bool,
    pub b_grasp: bool,
    pub b_lift: bool,
    pub b_retain: bool,
    pub b_delivery: bool,
}

/// Per-frame trace of the lift and hold window, every `every_frames`-th physics frame from the
/// first LIFT frame (and always the window's last evaluated frame): mission time, object rise
/// over its grasp-start height, tilt, grasp-reference distance and bilateral contact, the values
/// the lift and hold gates read.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HoldTrace {
    pub every_frames: u32,
    pub t_s: Vec<f64>,
    pub rise_m: Vec<f64>,
    pub tilt_deg: Vec<f64>,
    pub grasp_ref_distance_m: Vec<f64>,
    pub bilateral_contact: Vec<bool>,
}

/// Lift and hold measurements; a measurement not reached in the episode is `null`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiftMeasurements {
    #[serde(deserialize_with = "nullable")]
    pub peak_rise_m: Option<f64>,
    #[serde(deserialize_with = "nullable")]
    pub retained_rise_m: Option<f64>,
    #[serde(deserialize_with = "nullable")]
    pub contact_fraction: Option<f64>,
    #[serde(deserialize_with = "nullable")]
    pub final_contact: Option<bool>,
    #[serde(deserialize_with = "nullable")]
    pub min_separation_m: Option<f64>,
    #[serde(deserialize_with = "nullable")]
    pub max_tilt_deg: Option<f64>,
    #[serde(deserialize_with = "nullable")]
    pub max_grasp_ref_distance_m: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathsM {
    /// `null` when the guider is parked (sequential schedule).
    #[serde(deserialize_with = "nullable")]
    pub guider: Option<f64>,
    pub fetcher: f64,
    pub total: f64,
}

/// Length of each route segment driven; `null` for a route not used in the episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentsM {
    #[serde(rename = "fetcher.start_final", deserialize_with = "nullable")]
    pub fetcher_start_final: Option<f64>,
    #[serde(rename = "fetcher.final_pickup", deserialize_with = "nullable")]
    pub fetcher_final_pickup: Option<f64>,
    #[serde(rename = "fetcher.start_pickup", deserialize_with = "nullable")]
    pub fetcher_start_pickup: Option<f64>,
    #[serde(rename = "fetcher.pickup_final", deserialize_with = "nullable")]
    pub fetcher_pickup_final: Option<f64>,
    #[serde(rename = "guider.start_final", deserialize_with = "nullable")]
    pub guider_start_final: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timings {
    pub wall_s: f64,
    pub plan_s: f64,
}

/// One episode's run record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunRecord {
    pub schema_version: u32,
    pub episode_id: String,
    pub scene: String,
    pub seed: u64,
    pub provenance: Provenance,
    pub schedule: Schedule,
    pub backend: String,
    pub plan: PlanSection,
    #[serde(deserialize_with = "nullable")]
    pub llm: Option<LlmSection>,
    pub perturbation: Map<String, Value>,
    pub config: ConfigSection,
    pub actions: Vec<ActionRecord>,
    pub terminal: Terminal,
    pub success: bool,
    #[serde(deserialize_with = "nullable")]
    pub first_failed_gate: Option<String>,
    pub failed_checks: Vec<String>,
    #[serde(deserialize_with = "nullable")]
    pub makespan_s: Option<f64>,
    pub sim_time_s: f64,
    #[serde(deserialize_with = "nullable")]
    pub lift: Option<LiftMeasurements>,
    pub paths_m: PathsM,
    pub segments_m: SegmentsM,
    /// Id of the action whose gate failed first (absent or null when none failed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failed_action: Option<String>,
    /// Physics frames evaluated in the hold window.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold_frames: Option<u32>,
    /// Controller mode changes per robot with sim timestamps (stage, approach, close, lift, ...).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mode_transitions: Option<Vec<ModeTransition>>,
    /// Lift and hold trace (absent in records written before it was recorded, and where the
    /// episode never reached LIFT).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold_trace: Option<HoldTrace>,
    /// Registered-pose alignment of the arm: the base pose it was solved from and the IK errors
    /// (absent in records written before it was recorded, and where the fetcher never stopped).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alignment: Option<Map<String, Value>>,
    /// The schedule choice of an episode run with `--schedule auto` (absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule_choice: Option<ScheduleChoice>,
    /// Each repair of the episode (`config.replan` > 0): its trigger (the feedback event), the
    /// planner's answer, its validation and compiled actions, and its planning latency, which is
    /// not mission time. Absent where no gate failed or replanning was off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub repairs: Option<Vec<Map<String, Value>>>,
    pub timings: Timings,
    pub code_version: String,
}

/// One controller mode change of one robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModeTransition {
    pub robot: String,
    pub mode: String,
    pub route: Option<String>,
    pub time_s: f64,
}

fn rec(msg: String) -> Error {
    Error::Record(msg)
}

/// Episode id of an episode key: `"{scene}-s{seed:02d}-{provenance}-{schedule}"`.
pub fn episode_id(scene: &str, seed: u64, provenance: Provenance, schedule: Schedule) -> String {
    let p = match provenance {
        Provenance::Scripted => "scripted",
        Provenance::Online => "online",
    };
    episode_id_of_source(scene, seed, p, schedule)
}

/// Episode id of an episode of a named plan source: `"{scene}-s{seed:02d}-{source}-{schedule}"`,
/// where `source` is `scripted`, `online` (the built-in LLM) or a custom planner's label.
pub fn episode_id_of_source(scene: &str, seed: u64, source: &str, schedule: Schedule) -> String {
    format!("{scene}-s{seed:02}-{source}-{schedule}")
}

/// Whether `label` is a custom planner label: 1-64 letters, digits, `_`, `.`, `-`, starting
/// with a letter or digit, and not a built-in plan source (`scripted`, `online`); the rule of
/// `guidefetch.planners.check_label`.
fn is_planner_label(label: &str) -> bool {
    let mut chars = label.chars();
    let first_ok = chars.next().is_some_and(|c| c.is_ascii_alphanumeric());
    first_ok
        && label.len() <= 64
        && chars.all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-'))
        && !matches!(label, "scripted" | "online")
}

impl RunRecord {
    /// The plan source of the record: `scripted`, `online` (the built-in LLM), or for an online
    /// episode of a custom planner (`config.llm.api == "planner"`) the planner's label
    /// (`config.llm.planner`, which must then be a planner label).
    pub fn plan_source(&self) -> Result<String> {
        let custom = self.config.llm.as_ref().filter(|llm| llm.get("api").and_then(Value::as_str) == Some("planner"));
        match (self.provenance, custom) {
            (Provenance::Scripted, _) => Ok("scripted".to_owned()),
            (Provenance::Online, None) => Ok("online".to_owned()),
            (Provenance::Online, Some(llm)) => match llm.get("planner").and_then(Value::as_str) {
                Some(label) if is_planner_label(label) => Ok(label.to_owned()),
                _ => Err(rec(format!(
                    "config.llm.planner: a custom planner's record (config.llm.api \"planner\") names its planner \
                     label (1-64 letters, digits, '_', '.', '-', not 'scripted' or 'online'), found {}",
                    llm.get("planner").map_or("nothing".to_owned(), Value::to_string)
                ))),
            },
        }
    }

    /// Checks beyond the types: schema version, episode id, finite numbers. The episode id is
    /// `"{scene}-s{seed:02d}-{source}-{schedule}"` with the record's [`plan_source`](Self::plan_source):
    /// a custom planner's episodes carry its label where the built-in sources have their provenance.
    pub fn check(&self) -> Result<()> {
        if self.schema_version != SCHEMA_VERSION {
            return Err(rec(format!(
                "schema_version: expected {SCHEMA_VERSION}, found {} (records of another layout need a migration)",
                self.schema_version
            )));
        }
        let source = self.plan_source()?;
        let want = match &self.schedule_choice {
            None => episode_id_of_source(&self.scene, self.seed, &source, self.schedule),
            Some(c) => {
                if c.requested != "auto" {
                    return Err(rec(format!("schedule_choice.requested: expected \"auto\", found {:?}", c.requested)));
                }
                if c.chosen != self.schedule {
                    return Err(rec(format!(
                        "schedule_choice.chosen: expected the record's schedule {}, found {}",
                        self.schedule, c.chosen
                    )));
                }
                format!("{}-s{:02}-{source}-auto", self.scene, self.seed)
            }
        };
        if self.episode_id != want {
            let key = if source == "scripted" || source == "online" {
                "(scene, seed, provenance, schedule)"
            } else {
                "(scene, seed, config.llm.planner, schedule)"
            };
            return Err(rec(format!("episode_id: expected {want:?} from {key}, found {:?}", self.episode_id)));
        }
        Ok(())
    }
}

/// Path of the first non-finite number in a value (serde_json cannot hold one, but a number
/// beyond f64 range in the text is caught by the JSON layer as `schema.range`).
fn first_non_finite(v: &Value, path: &str) -> Option<String> {
    match v {
        Value::Number(n) => n.as_f64().filter(|f| !f.is_finite()).map(|_| path.to_owned()),
        Value::Array(a) => a.iter().enumerate().find_map(|(i, x)| first_non_finite(x, &format!("{path}[{i}]"))),
        Value::Object(o) => o.iter().find_map(|(k, x)| first_non_finite(x, &format!("{path}.{k}"))),
        _ => None,
    }
}

/// Parse a record strictly and return it; see the module docs for what is rejected.
pub fn parse_record(json: &str) -> Result<RunRecord> {
    let doc = parse_json_document(json.trim()).map_err(|e| {
        let v: Vec<Violation> = e.violations();
        rec(format!(
            "not one JSON document ({}): {}",
            v.first().map(|x| x.rule.as_str()).unwrap_or("?"),
            v.first().map(|x| x.message.as_str()).unwrap_or("")
        ))
    })?;
    if let Some(k) = doc.duplicate_keys.first() {
        return Err(rec(format!("field {k:?} appears more than once in one object")));
    }
    record_from_value(doc.value)
}

/// A record from a JSON value (what [`parse_record`] reads from text, or what the binding builds
/// from a Python dict, strictly); the same checks from there on.
pub fn record_from_value(value: Value) -> Result<RunRecord> {
    if let Some(p) = first_non_finite(&value, "$") {
        return Err(rec(format!("{p}: non-finite number")));
    }
    if let Some(v) = value.get("schema_version") {
        if v.as_u64() != Some(SCHEMA_VERSION as u64) {
            return Err(rec(format!("schema_version: expected {SCHEMA_VERSION}, found {v}")));
        }
    }
    let r: RunRecord = serde_json::from_value(value).map_err(|e| rec(format!("record does not match schema {SCHEMA_VERSION}: {e}")))?;
    r.check()?;
    Ok(r)
}

/// Canonical JSON of a record (fields in declaration order, free-form maps sorted).
pub fn to_canonical_json(r: &RunRecord) -> Result<String> {
    serde_json::to_string(r).map_err(|e| rec(format!("cannot serialize record: {e}")))
}

/// `check_record(record_json)` of the Python API.
pub fn check_record(json: &str) -> Result<String> {
    to_canonical_json(&parse_record(json)?)
}
