//! What every request passes through on its way in and out, in one layer:
//! a request id (taken from `x-request-id` or counted, and sent back), CORS
//! for any origin, a span and one log line per response, the request
//! deadline, and JSON bodies for error responses that did not come from our
//! handlers (extractor rejections, the deadline).
//!
//! One hand-written layer instead of five from tower-http and axum: a
//! profile of 64 KiB ranges from the block cache put those layers at about a
//! third of the server's user time per request (the CORS layer cloned its
//! whole configuration per request, the trace layer wrapped every body,
//! each `Router::layer` boxed one more service per route, the request id was
//! formatted and parsed twice). Here a response that is ready at once costs
//! a counter, a few static headers and, only when logging at `info` is on,
//! a span and a clock read.

use super::error::json_error;
use axum::body::Body;
use axum::http::{HeaderMap, HeaderName, HeaderValue, Method, Request, StatusCode, header};
use axum::response::{IntoResponse, Response};
use std::convert::Infallible;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::time::{Instant, Sleep};
use tracing::Span;

const X_REQUEST_ID: HeaderName = HeaderName::from_static("x-request-id");

/// Caches may not give one origin's answer to another's preflight.
const VARY: HeaderValue = HeaderValue::from_static(
    "origin, access-control-request-method, access-control-request-headers",
);
/// What a range reader on another origin needs to see.
const EXPOSE: HeaderValue =
    HeaderValue::from_static("etag,content-range,accept-ranges,content-length,last-modified");
const ANY: HeaderValue = HeaderValue::from_static("*");

/// The layer; one per router, shared by its routes.
#[derive(Clone)]
pub struct FrontLayer {
    shared: Arc<Shared>,
}

struct Shared {
    limit: Duration,
    /// Request ids: a process-wide count (unique per run, cheap, readable
    /// in logs).
    next_id: AtomicU64,
}

impl FrontLayer {
    /// Requests get `limit` to produce their response's head.
    pub fn new(limit: Duration) -> FrontLayer {
        FrontLayer {
            shared: Arc::new(Shared {
                limit,
                next_id: AtomicU64::new(1),
            }),
        }
    }
}

impl<S> tower::Layer<S> for FrontLayer {
    type Service = Front<S>;

    fn layer(&self, inner: S) -> Front<S> {
        Front {
            inner,
            shared: Arc::clone(&self.shared),
        }
    }
}

/// The service [`FrontLayer`] makes.
#[derive(Clone)]
pub struct Front<S> {
    inner: S,
    shared: Arc<Shared>,
}

impl<S, B> tower::Service<Request<B>> for Front<S>
where
    S: tower::Service<Request<B>, Response = Response, Error = Infallible>,
{
    type Response = Response;
    type Error = Infallible;
    type Future = FrontFuture<S::Future>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Infallible>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, mut req: Request<B>) -> Self::Future {
        // Every OPTIONS is a preflight here: no route answers OPTIONS.
        if req.method() == Method::OPTIONS {
            return FrontFuture {
                stage: Stage::Done {
                    res: Some(preflight()),
                },
                id: None,
                span: Span::none(),
                started: None,
            };
        }
        let id = match req.headers().get(X_REQUEST_ID) {
            Some(v) => v.clone(),
            None => {
                let v = hex_id(self.shared.next_id.fetch_add(1, Ordering::Relaxed));
                req.headers_mut().insert(X_REQUEST_ID, v.clone());
                v
            }
        };
        // The field values are only evaluated when the span is enabled.
        let span = tracing::info_span!(
            "request",
            id = id.to_str().unwrap_or("-"),
            method = %req.method(),
            uri = %req.uri(),
        );
        let started = (!span.is_disabled()).then(std::time::Instant::now);
        let fut = {
            let _in = span.enter();
            self.inner.call(req)
        };
        FrontFuture {
            stage: Stage::Call {
                fut,
                due: Instant::now() + self.shared.limit,
                timer: None,
            },
            id: Some(id),
            span,
            started,
        }
    }
}

pin_project_lite::pin_project! {
    /// The handler's future, then the finishing touches on its response.
    pub struct FrontFuture<F> {
        #[pin]
        stage: Stage<F>,
        id: Option<HeaderValue>,
        span: Span,
        started: Option<std::time::Instant>,
    }
}

pin_project_lite::pin_project! {
    #[project = StageProj]
    enum Stage<F> {
        Call {
            #[pin]
            fut: F,
            due: Instant,
            // Armed only when the handler's first poll is pending: a timer
            // due before the runtime's next wake-up makes it wake its own
            // I/O driver (an eventfd write, one more epoll_wait) even when
            // the response is ready at once, as a cached range is.
            timer: Option<Pin<Box<Sleep>>>,
        },
        // An error response's body being read to be rewritten as JSON.
        Json {
            fut: Pin<Box<dyn Future<Output = Response> + Send>>,
        },
        Done {
            res: Option<Response>,
        },
    }
}

impl<F> Future for FrontFuture<F>
where
    F: Future<Output = Result<Response, Infallible>>,
{
    type Output = Result<Response, Infallible>;

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let mut this = self.project();
        let _in = this.span.enter();
        let res = loop {
            match this.stage.as_mut().project() {
                StageProj::Call { fut, due, timer } => {
                    let res = match fut.poll(cx) {
                        Poll::Ready(Ok(res)) => res,
                        Poll::Ready(Err(e)) => match e {},
                        Poll::Pending => {
                            let due = *due;
                            let t = timer
                                .get_or_insert_with(|| Box::pin(tokio::time::sleep_until(due)));
                            if t.as_mut().poll(cx).is_pending() {
                                return Poll::Pending;
                            }
                            StatusCode::REQUEST_TIMEOUT.into_response()
                        }
                    };
                    if needs_json(&res) {
                        this.stage.set(Stage::Json {
                            fut: Box::pin(to_json(res)),
                        });
                    } else {
                        break res;
                    }
                }
                StageProj::Json { fut } => match fut.as_mut().poll(cx) {
                    Poll::Ready(res) => break res,
                    Poll::Pending => return Poll::Pending,
                },
                StageProj::Done { res } => {
                    // A preflight: complete already. Polled again after
                    // completion (a contract breach): an empty 500.
                    let res = res
                        .take()
                        .unwrap_or_else(|| StatusCode::INTERNAL_SERVER_ERROR.into_response());
                    return Poll::Ready(Ok(res));
                }
            }
        };
        this.stage.set(Stage::Done { res: None });
        Poll::Ready(Ok(finish(res, this.id.take(), *this.started)))
    }
}

/// `n` in lower-case hex, at least eight digits (what `{n:08x}` writes,
/// without the formatting machinery).
fn hex_id(n: u64) -> HeaderValue {
    let digits = (16 - n.leading_zeros() as usize / 4).max(8);
    let v: Vec<u8> = (0..digits)
        .rev()
        .map(|i| b"0123456789abcdef"[(n >> (4 * i)) as usize & 15])
        .collect();
    HeaderValue::try_from(v).unwrap_or_else(|_| HeaderValue::from_static("-"))
}

/// The headers every response gets, and its log line.
fn finish(
    mut res: Response,
    id: Option<HeaderValue>,
    started: Option<std::time::Instant>,
) -> Response {
    let not_modified = res.status() == StatusCode::NOT_MODIFIED;
    let h = res.headers_mut();
    if not_modified {
        // The router sets `content-length: 0` on empty bodies; on a 304 it
        // would claim the archive is empty (RFC 9110 §8.6).
        h.remove(header::CONTENT_LENGTH);
    }
    if let Some(id) = id
        && !h.contains_key(X_REQUEST_ID)
    {
        h.insert(X_REQUEST_ID, id);
    }
    cors(h);
    h.insert(header::ACCESS_CONTROL_EXPOSE_HEADERS, EXPOSE);
    if let Some(t) = started {
        let latency = format_args!("{} ms", t.elapsed().as_millis());
        let status = res.status().as_u16();
        if res.status().is_server_error() {
            tracing::error!(%latency, status, "response failed");
        } else {
            tracing::info!(%latency, status, "finished processing request");
        }
    }
    res
}

/// The answer to a CORS preflight: GET and HEAD with the headers a range
/// reader sends, cached for an hour.
fn preflight() -> Response {
    let mut res = Response::new(Body::empty());
    let h = res.headers_mut();
    cors(h);
    h.insert(
        header::ACCESS_CONTROL_ALLOW_METHODS,
        HeaderValue::from_static("GET,HEAD,OPTIONS"),
    );
    h.insert(
        header::ACCESS_CONTROL_ALLOW_HEADERS,
        HeaderValue::from_static("range,if-none-match,if-modified-since,if-range"),
    );
    h.insert(
        header::ACCESS_CONTROL_MAX_AGE,
        HeaderValue::from_static("3600"),
    );
    res
}

/// What every answer, preflight or not, says for CORS: any origin may read
/// it, and it varies with the request's origin headers.
fn cors(h: &mut HeaderMap) {
    h.append(header::VARY, VARY);
    h.insert(header::ACCESS_CONTROL_ALLOW_ORIGIN, ANY);
}

/// An error that is not JSON yet (416 keeps its empty body and
/// `content-range`, as range readers expect).
fn needs_json(res: &Response) -> bool {
    let s = res.status();
    (s.is_client_error() || s.is_server_error())
        && s != StatusCode::RANGE_NOT_SATISFIABLE
        && !res
            .headers()
            .get(header::CONTENT_TYPE)
            .is_some_and(|v| v.as_bytes().starts_with(b"application/json"))
}

/// The same error as `{"error": text, "status": code}`, its other headers kept.
async fn to_json(res: Response) -> Response {
    let s = res.status();
    let (parts, body) = res.into_parts();
    let text = axum::body::to_bytes(body, 4096).await.unwrap_or_default();
    let text = String::from_utf8_lossy(&text);
    let msg = if text.trim().is_empty() {
        s.canonical_reason().unwrap_or("error").to_string()
    } else {
        text.trim().to_string()
    };
    let mut out = json_error(s, &msg);
    for (k, v) in parts.headers.iter() {
        if k != header::CONTENT_TYPE && k != header::CONTENT_LENGTH {
            out.headers_mut().insert(k.clone(), v.clone());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use tower::{Layer, ServiceExt};

    async fn answer(wait: Duration) -> Result<Response, Infallible> {
        tokio::time::sleep(wait).await;
        Ok(StatusCode::OK.into_response())
    }

    /// A response inside the limit passes; one past it is a JSON 408 once
    /// the limit has passed since the call (the late handler would take 10 s).
    #[tokio::test]
    async fn late_responses_become_408_at_the_deadline() {
        let limit = Duration::from_millis(200);
        let svc = |wait| {
            FrontLayer::new(limit).layer(tower::service_fn(move |_: Request<Body>| answer(wait)))
        };
        let r = svc(Duration::from_millis(20))
            .oneshot(Request::new(Body::empty()))
            .await
            .expect("infallible");
        assert_eq!(r.status(), StatusCode::OK);
        let started = Instant::now();
        let r = svc(Duration::from_secs(10))
            .oneshot(Request::new(Body::empty()))
            .await
            .expect("infallible");
        assert_eq!(r.status(), StatusCode::REQUEST_TIMEOUT);
        let took = started.elapsed();
        assert!(took >= limit && took < Duration::from_secs(10), "{took:?}");
        assert_eq!(r.headers()[header::CONTENT_TYPE], "application/json");
        let body = axum::body::to_bytes(r.into_body(), 4096)
            .await
            .expect("body");
        let v: serde_json::Value = serde_json::from_slice(&body).expect("json");
        assert_eq!(v["status"], 408);
    }

    /// A ready response creates no timer at all.
    #[tokio::test]
    async fn a_ready_response_arms_no_timer() {
        let mut f = Box::pin(FrontFuture {
            stage: Stage::Call {
                fut: std::future::ready(Ok::<_, Infallible>(StatusCode::OK.into_response())),
                due: Instant::now() + Duration::from_secs(1),
                timer: None,
            },
            id: None,
            span: Span::none(),
            started: None,
        });
        let waker = std::task::Waker::noop();
        let mut cx = Context::from_waker(waker);
        assert!(f.as_mut().poll(&mut cx).is_ready());
        assert!(matches!(f.stage, Stage::Done { .. }));
    }

    /// The same digits `format!("{n:08x}")` writes.
    #[test]
    fn hex_ids_match_the_formatter() {
        for n in [
            0,
            1,
            0xabc,
            0xffff_ffff,
            0x1_0000_0000,
            0x1234_5678_9abc,
            u64::MAX,
        ] {
            assert_eq!(hex_id(n), format!("{n:08x}").as_str(), "{n}");
        }
    }

    /// Ids are counted unless the client sent one, and come back either way.
    #[tokio::test]
    async fn request_ids_are_counted_or_kept_and_sent_back() {
        let svc = FrontLayer::new(Duration::from_secs(1)).layer(tower::service_fn(
            |req: Request<Body>| async move {
                // The handler sees the id the response will carry.
                let mut res = StatusCode::OK.into_response();
                let seen = req.headers()[X_REQUEST_ID].clone();
                res.headers_mut().insert("x-seen", seen);
                Ok::<_, Infallible>(res)
            },
        ));
        let a = svc
            .clone()
            .oneshot(Request::new(Body::empty()))
            .await
            .expect("ok");
        let b = svc
            .clone()
            .oneshot(Request::new(Body::empty()))
            .await
            .expect("ok");
        assert_eq!(a.headers()[X_REQUEST_ID], "00000001");
        assert_eq!(b.headers()[X_REQUEST_ID], "00000002");
        assert_eq!(b.headers()["x-seen"], "00000002");
        let mut req = Request::new(Body::empty());
        req.headers_mut()
            .insert(X_REQUEST_ID, HeaderValue::from_static("abc"));
        let c = svc.oneshot(req).await.expect("ok");
        assert_eq!(c.headers()[X_REQUEST_ID], "abc");
        assert_eq!(c.headers()[header::ACCESS_CONTROL_ALLOW_ORIGIN], "*");
    }
}
