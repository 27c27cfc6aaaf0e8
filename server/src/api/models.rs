//! `/api/models`: training from a demonstration, list, get.

use super::prelude::*;

/// Training options; every field but the source is optional (TABLE I defaults).
#[derive(Debug, Clone, Default, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TrainRequest {
    /// Number of kernels N. Default 110.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kernels: Option<usize>,
    /// a_z of eq. (1). Default 20.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_z: Option<f64>,
    /// b_z of eq. (1). Default 5.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b_z: Option<f64>,
    /// a_x of eq. (4). Default 3.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_x: Option<f64>,
    /// Width of the differentiation window, s. Default 0.1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub smoothing_window: Option<f64>,
}

impl TrainRequest {
    fn options(&self) -> TrainOptions {
        let d = TrainOptions::default();
        TrainOptions {
            dmp: DmpParams {
                a_z: self.a_z.unwrap_or(d.dmp.a_z),
                b_z: self.b_z.unwrap_or(d.dmp.b_z),
                a_x: self.a_x.unwrap_or(d.dmp.a_x),
                kernels: self.kernels.unwrap_or(d.dmp.kernels),
            },
            smoothing_window: self.smoothing_window.unwrap_or(d.smoothing_window),
        }
    }
}

/// `POST /api/models`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct CreateModel {
    /// The demonstration to learn.
    pub demonstration_id: i64,
    /// Number of kernels N. Default 110.
    #[serde(default)]
    pub kernels: Option<usize>,
    /// a_z of eq. (1). Default 20.
    #[serde(default)]
    pub a_z: Option<f64>,
    /// b_z of eq. (1). Default 5.
    #[serde(default)]
    pub b_z: Option<f64>,
    /// a_x of eq. (4). Default 3.
    #[serde(default)]
    pub a_x: Option<f64>,
    /// Width of the differentiation window, s. Default 0.1.
    #[serde(default)]
    pub smoothing_window: Option<f64>,
}

impl CreateModel {
    fn options(&self) -> TrainRequest {
        TrainRequest {
            kernels: self.kernels,
            a_z: self.a_z,
            b_z: self.b_z,
            a_x: self.a_x,
            smoothing_window: self.smoothing_window,
        }
    }
}

/// A model with its DMP.
#[derive(Debug, Serialize, ToSchema)]
pub(super) struct ModelFull {
    /// What the list shows.
    #[serde(flatten)]
    pub info: ModelInfo,
    /// The DMP in the model file format (docs/control.md), as `phri dmp` and the bridge read it.
    #[schema(value_type = Object)]
    pub dmp: serde_json::Value,
}

/// One training counted in `trainings` while it lives.
struct TrainingSlot<'a>(&'a AppState);

impl<'a> TrainingSlot<'a> {
    /// A slot, or 429 (`Retry-After: 1`) when `limits.trainings` run already.
    fn admit(state: &'a AppState) -> ApiResult<Self> {
        let max = state.config.limits.trainings;
        state
            .trainings
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < max).then_some(n + 1)
            })
            .map(|_| TrainingSlot(state))
            .map_err(|_| {
                ApiError::too_many(
                    "limits.trainings",
                    format!("{max} trainings run already, the most limits.trainings allows"),
                    1,
                )
            })
    }
}

impl Drop for TrainingSlot<'_> {
    fn drop(&mut self) {
        self.0.trainings.fetch_sub(1, Ordering::AcqRel);
    }
}

/// Trains within `limits.training_s`, giving up when `cancel` is set (the request was
/// dropped); the kernels within `limits.kernels`.
pub(super) fn train_model(
    state: &AppState,
    demo: &Demonstration,
    req: &TrainRequest,
    cancel: &AtomicBool,
) -> ApiResult<DmpModel> {
    let limits = &state.config.limits;
    let _slot = TrainingSlot::admit(state)?;
    let opts = req.options();
    if opts.dmp.kernels > limits.kernels {
        return Err(ApiError::limited(
            StatusCode::UNPROCESSABLE_ENTITY,
            "limits.kernels",
            format!(
                "kernels = {} is above limits.kernels = {}",
                opts.dmp.kernels, limits.kernels
            ),
        )
        .at("kernels"));
    }
    check_demonstration(demo, limits)?;
    let deadline = std::time::Instant::now() + Duration::from_secs_f64(limits.training_s);
    let stop = || cancel.load(Ordering::Relaxed) || std::time::Instant::now() >= deadline;
    match control::train_and_evaluate_until(demo, &opts, &stop) {
        Ok(Some(model)) => Ok(model),
        Ok(None) => Err(ApiError::limited(
            StatusCode::SERVICE_UNAVAILABLE,
            "limits.training_s",
            format!(
                "training stopped after limits.training_s = {} s (or the request went away); \
                 fewer kernels or a shorter demonstration train faster",
                limits.training_s
            ),
        )),
        Err(e) => {
            // TrainOptions' fields are `dmp.kernels`, `smoothing_window`, ...: ours are flat.
            let field = e.field.strip_prefix("dmp.").unwrap_or(e.field).to_string();
            Err(ApiError::invalid(e.to_string()).at(field))
        }
    }
}

/// A demonstration within `limits.demonstration_samples` and `limits.demonstration_duration_s`.
pub(super) fn check_demonstration(
    demo: &Demonstration,
    limits: &crate::config::LimitsSection,
) -> ApiResult<()> {
    let n = demo.times().len();
    if n > limits.demonstration_samples {
        return Err(ApiError::limited(
            StatusCode::UNPROCESSABLE_ENTITY,
            "limits.demonstration_samples",
            format!(
                "the demonstration has {n} samples, more than limits.demonstration_samples = {}",
                limits.demonstration_samples
            ),
        )
        .at("body"));
    }
    let d = demo.duration();
    if d > limits.demonstration_duration_s {
        return Err(ApiError::limited(
            StatusCode::UNPROCESSABLE_ENTITY,
            "limits.demonstration_duration_s",
            format!(
                "the demonstration lasts {d:.1} s, longer than limits.demonstration_duration_s = {} s",
                limits.demonstration_duration_s
            ),
        )
        .at("body"));
    }
    Ok(())
}

/// Trains a DMP from a demonstration.
#[utoipa::path(post, path = "/api/models", tag = "models", request_body = CreateModel,
    responses((status = 201, body = ModelInfo),
        (status = "4XX", body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
pub(super) async fn create_model(
    State(state): State<AppState>,
    JsonBody(req): JsonBody<CreateModel>,
) -> ApiResult<Response> {
    let cancel = CancelOnDrop::default();
    let flag = cancel.flag();
    let info = blocking(move || {
        let (_, demo) = state
            .db
            .demonstration(req.demonstration_id)?
            .ok_or_else(|| {
                ApiError::not_found("demonstration", req.demonstration_id).at("demonstration_id")
            })?;
        let options = req.options();
        let model = train_model(&state, &demo, &options, &flag)?;
        Ok(state.db.insert_model(&NewModel {
            parent_id: None,
            demonstration_id: Some(req.demonstration_id),
            run_id: None,
            options: serde_json::to_value(&options).unwrap_or_default(),
            model: &model,
        })?)
    })
    .await?;
    drop(cancel);
    Ok(created(info))
}

/// Every model, oldest first.
#[utoipa::path(get, path = "/api/models", tag = "models", responses((status = 200, body = Vec<ModelInfo>)))]
pub(super) async fn list_models(State(state): State<AppState>) -> ApiResult<Json<Vec<ModelInfo>>> {
    blocking(move || Ok(Json(state.db.models()?))).await
}

/// One model with its DMP.
#[utoipa::path(get, path = "/api/models/{id}", tag = "models",
    params(("id" = i64, Path, description = "model id")),
    responses((status = 200, body = ModelFull), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub(super) async fn get_model(
    State(state): State<AppState>,
    Id(id): Id,
) -> ApiResult<Json<ModelFull>> {
    blocking(move || {
        let (info, json) = state
            .db
            .model(id)?
            .ok_or_else(|| ApiError::not_found("model", id))?;
        Ok(Json(ModelFull {
            info,
            dmp: serde_json::from_str(&json).unwrap_or_default(),
        }))
    })
    .await
}
