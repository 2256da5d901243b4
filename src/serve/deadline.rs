//! The request timeout, armed only when a response has to wait.
//!
//! tower-http's timeout registers a timer for every request, and a timer
//! due before the runtime's next wake-up makes it wake its own I/O driver
//! (an `eventfd` write and one more `epoll_wait`) even when the response is
//! ready at once, as a cached range is. This layer polls the handler first
//! and creates the timer only if that poll is pending; the deadline is
//! still counted from the request's arrival, and an expired request gets
//! the same empty 408 that tower-http's `TimeoutLayer` gives (which the
//! router's error layer then turns into JSON).

use axum::http::{Request, StatusCode};
use axum::response::{IntoResponse, Response};
use std::future::Future;
use std::pin::Pin;
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::time::{Instant, Sleep};

/// Answers 408 once a request has taken longer than `limit` to produce its
/// response's head.
#[derive(Debug, Clone, Copy)]
pub struct DeadlineLayer {
    limit: Duration,
}

impl DeadlineLayer {
    /// A deadline of `limit` per request.
    pub fn new(limit: Duration) -> DeadlineLayer {
        DeadlineLayer { limit }
    }
}

impl<S> tower::Layer<S> for DeadlineLayer {
    type Service = Deadline<S>;

    fn layer(&self, inner: S) -> Deadline<S> {
        Deadline {
            inner,
            limit: self.limit,
        }
    }
}

/// The service [`DeadlineLayer`] makes.
#[derive(Debug, Clone)]
pub struct Deadline<S> {
    inner: S,
    limit: Duration,
}

impl<S, B> tower::Service<Request<B>> for Deadline<S>
where
    S: tower::Service<Request<B>, Response = Response>,
{
    type Response = Response;
    type Error = S::Error;
    type Future = DeadlineFuture<S::Future>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: Request<B>) -> Self::Future {
        DeadlineFuture {
            inner: self.inner.call(req),
            due: Instant::now() + self.limit,
            timer: None,
        }
    }
}

pin_project_lite::pin_project! {
    /// The handler's future with its deadline.
    pub struct DeadlineFuture<F> {
        #[pin]
        inner: F,
        due: Instant,
        timer: Option<Pin<Box<Sleep>>>,
    }
}

impl<F, E> Future for DeadlineFuture<F>
where
    F: Future<Output = Result<Response, E>>,
{
    type Output = Result<Response, E>;

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let this = self.project();
        if let Poll::Ready(r) = this.inner.poll(cx) {
            return Poll::Ready(r);
        }
        let due = *this.due;
        let timer = this
            .timer
            .get_or_insert_with(|| Box::pin(tokio::time::sleep_until(due)));
        match timer.as_mut().poll(cx) {
            Poll::Ready(()) => Poll::Ready(Ok(StatusCode::REQUEST_TIMEOUT.into_response())),
            Poll::Pending => Poll::Pending,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tower::{Layer, ServiceExt};

    async fn answer(wait: Duration) -> Result<Response, std::convert::Infallible> {
        tokio::time::sleep(wait).await;
        Ok(StatusCode::OK.into_response())
    }

    /// A response inside the limit passes; one past it is a 408 once the
    /// limit has passed since the call (the late handler would take 10 s).
    #[tokio::test]
    async fn late_responses_become_408_at_the_deadline() {
        let limit = Duration::from_millis(200);
        let svc = |wait| {
            DeadlineLayer::new(limit).layer(tower::service_fn(move |_: Request<()>| answer(wait)))
        };
        let r = svc(Duration::from_millis(20))
            .oneshot(Request::new(()))
            .await
            .expect("infallible");
        assert_eq!(r.status(), StatusCode::OK);
        let started = Instant::now();
        let r = svc(Duration::from_secs(10))
            .oneshot(Request::new(()))
            .await
            .expect("infallible");
        assert_eq!(r.status(), StatusCode::REQUEST_TIMEOUT);
        let took = started.elapsed();
        assert!(took >= limit && took < Duration::from_secs(10), "{took:?}");
    }

    /// A ready response creates no timer at all.
    #[tokio::test]
    async fn a_ready_response_arms_no_timer() {
        let mut f = Box::pin(DeadlineFuture {
            inner: std::future::ready(Ok::<_, std::convert::Infallible>(
                StatusCode::OK.into_response(),
            )),
            due: Instant::now() + Duration::from_secs(1),
            timer: None,
        });
        let waker = std::task::Waker::noop();
        let mut cx = Context::from_waker(waker);
        assert!(f.as_mut().poll(&mut cx).is_ready());
        assert!(f.timer.is_none());
    }
}
