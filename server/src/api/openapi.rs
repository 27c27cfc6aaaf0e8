//! The OpenAPI document, generated from the handlers' annotations, and its pages.

use super::prelude::*;

struct Security;

impl utoipa::Modify for Security {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
    }
}

/// The OpenAPI document, generated from the handlers' annotations.
#[derive(OpenApi)]
#[openapi(
    info(title = "phri server", description = "Demonstrations, DMP training and retraining, cycles, gains, runs and live state of the phri shared-control system. Mutating requests need `Authorization: Bearer <token>`."),
    paths(health, get_settings, put_settings, create_demonstration, demonstration_from_run, list_demonstrations,
        get_demonstration, delete_demonstration, create_model, list_models, get_model, list_runs, get_run,
        run_trace, run_mcap, retrain, list_robots, get_robot, get_gains, put_gains, start_cycle, stop_robot,
        reset_robot, teach, teleop, virtual_force, stream, create_ticket, create_session, get_session,
        delete_session),
    components(schemas(Problem, Health, Settings, DemonstrationInfo, DemonstrationFull, DemonstrationUpload, FromRun,
        ModelInfo, ModelFull, CreateModel, TrainRequest, RunInfo, RunSummary, RobotSummary, RobotDetail,
        StartCycle, Accepted, TeachBody, VirtualForce, TicketRequest, Ticket, Session, contract::Sample, contract::Mode, contract::HealthReport,
        contract::Percentiles, contract::RecordingKind)),
    modifiers(&Security),
    tags((name = "server"), (name = "demonstrations"), (name = "models"), (name = "runs"), (name = "robots"))
)]
pub struct ApiDoc;

pub(super) async fn openapi_json() -> Response {
    (
        [(header::CONTENT_TYPE, "application/json")],
        ApiDoc::openapi().to_json().unwrap_or_default(),
    )
        .into_response()
}

/// The REST reference page (`/api/docs`), which renders the OpenAPI document.
pub(super) async fn docs_page() -> Html<&'static str> {
    Html(include_str!("docs.html"))
}

/// The reference page's script (a file of its own: the CSP allows no inline script).
pub(super) async fn docs_script() -> Response {
    (
        [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
        include_str!("docs.js"),
    )
        .into_response()
}

/// The reference page's style.
pub(super) async fn docs_style() -> Response {
    (
        [(header::CONTENT_TYPE, "text/css; charset=utf-8")],
        include_str!("docs.css"),
    )
        .into_response()
}
