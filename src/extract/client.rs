//! A blocking client for OpenAI-compatible chat completions (`POST {endpoint}/chat/completions`: vLLM,
//! Ollama, llama.cpp's server, hosted APIs), with a connect and a whole-request timeout and retries with
//! exponential backoff for connection errors and 5xx answers. A timeout is not retried (a model that did not
//! answer in time would not the next time either).

use std::time::Duration;

use serde_json::Value;

/// Environment variables read for the API key (sent as `Authorization: Bearer KEY`), in this order.
pub const API_KEY_VARIABLES: [&str; 2] = ["KNOWDEMO_API_KEY", "OPENAI_API_KEY"];

/// How the client talks to the endpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct ClientOptions {
    /// The API base, e.g. `http://127.0.0.1:8000/v1` (`/chat/completions` is appended).
    pub endpoint: String,
    pub api_key: Option<String>,
    /// Longest wait for a whole request (connect, send, the model's answer), seconds.
    pub timeout_s: f64,
    /// Retries after a connection error or a 5xx answer (0: one attempt only).
    pub connection_retries: u32,
    /// Wait before the first retry, seconds; doubled before each further one.
    pub backoff_s: f64,
}

impl ClientOptions {
    /// Options for `endpoint` with the API key from [`API_KEY_VARIABLES`] and default retries.
    pub fn new(endpoint: &str, timeout_s: f64) -> ClientOptions {
        ClientOptions {
            endpoint: endpoint.trim_end_matches('/').to_string(),
            api_key: API_KEY_VARIABLES
                .iter()
                .find_map(|v| std::env::var(v).ok().filter(|k| !k.is_empty())),
            timeout_s,
            connection_retries: 3,
            backoff_s: 0.5,
        }
    }

    /// The full URL of the chat completions call.
    pub fn url(&self) -> String {
        format!("{}/chat/completions", self.endpoint)
    }
}

/// Errors of a chat call. Each names the URL.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClientError {
    #[error("{url}: the endpoint is unreachable after {attempts} attempt(s): {message}")]
    Unreachable {
        url: String,
        attempts: u32,
        message: String,
    },
    #[error("{url}: no answer within {timeout_s} s (--timeout-s); the endpoint hangs or the model is too slow")]
    Timeout { url: String, timeout_s: f64 },
    #[error("{url}: HTTP {status} after {attempts} attempt(s): {body}")]
    Status {
        url: String,
        status: u16,
        attempts: u32,
        body: String,
    },
    #[error("{url}: the response is not a chat completion: {message}")]
    NotCompletion { url: String, message: String },
    #[error("invalid timeout {timeout_s} s; expected a positive number of seconds")]
    BadTimeout { timeout_s: f64 },
}

/// A chat completion: the raw response document and the text of its first choice.
#[derive(Debug, Clone, PartialEq)]
pub struct Completion {
    pub response: Value,
    pub content: String,
    /// Attempts it took (retries after connection errors and 5xx answers + 1).
    pub attempts: u32,
}

fn excerpt(s: &str) -> String {
    let t: String = s.chars().take(300).collect();
    if t.len() < s.len() {
        format!("{t}...")
    } else {
        t
    }
}

fn is_timeout(t: &ureq::Transport) -> bool {
    let mut source: Option<&(dyn std::error::Error + 'static)> = std::error::Error::source(t);
    while let Some(e) = source {
        if let Some(io) = e.downcast_ref::<std::io::Error>() {
            if matches!(
                io.kind(),
                std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock
            ) {
                return true;
            }
        }
        source = e.source();
    }
    t.to_string().contains("timed out")
}

/// Posts `body` (a chat completions request) and returns the first choice's message content.
///
/// Errors: [`ClientError`]: unreachable after the retries, a timeout, an HTTP error status, a response that
/// is not a chat completion.
pub fn chat(options: &ClientOptions, body: &Value) -> Result<Completion, ClientError> {
    let url = options.url();
    if !(options.timeout_s.is_finite() && options.timeout_s > 0.0) {
        return Err(ClientError::BadTimeout {
            timeout_s: options.timeout_s,
        });
    }
    let timeout = Duration::from_secs_f64(options.timeout_s);
    let agent = ureq::AgentBuilder::new()
        .timeout_connect(timeout.min(Duration::from_secs(10)))
        .timeout(timeout)
        .build();
    let text = body.to_string();
    let mut attempt = 0;
    loop {
        attempt += 1;
        let mut request = agent.post(&url).set("Content-Type", "application/json");
        if let Some(key) = &options.api_key {
            request = request.set("Authorization", &format!("Bearer {key}"));
        }
        let retry = match request.send_string(&text) {
            Ok(response) => {
                let raw = response.into_string().map_err(|e| {
                    if e.kind() == std::io::ErrorKind::TimedOut
                        || e.kind() == std::io::ErrorKind::WouldBlock
                    {
                        ClientError::Timeout {
                            url: url.clone(),
                            timeout_s: options.timeout_s,
                        }
                    } else {
                        ClientError::NotCompletion {
                            url: url.clone(),
                            message: format!("cannot read the body: {e}"),
                        }
                    }
                })?;
                return completion(&url, &raw, attempt);
            }
            Err(ureq::Error::Status(status, response)) => {
                let body = excerpt(&response.into_string().unwrap_or_default());
                let err = ClientError::Status {
                    url: url.clone(),
                    status,
                    attempts: attempt,
                    body,
                };
                if status < 500 {
                    return Err(err);
                }
                err
            }
            Err(ureq::Error::Transport(t)) => {
                if is_timeout(&t) {
                    return Err(ClientError::Timeout {
                        url: url.clone(),
                        timeout_s: options.timeout_s,
                    });
                }
                ClientError::Unreachable {
                    url: url.clone(),
                    attempts: attempt,
                    message: t.to_string(),
                }
            }
        };
        if attempt > options.connection_retries {
            return Err(retry);
        }
        let wait = options.backoff_s * 2f64.powi(attempt as i32 - 1);
        std::thread::sleep(Duration::from_secs_f64(wait.clamp(0.0, 60.0)));
    }
}

fn completion(url: &str, raw: &str, attempts: u32) -> Result<Completion, ClientError> {
    let not = |message: String| ClientError::NotCompletion {
        url: url.to_string(),
        message,
    };
    let response: Value = serde_json::from_str(raw)
        .map_err(|e| not(format!("not JSON ({e}); it begins {:?}", excerpt(raw))))?;
    let content = response
        .pointer("/choices/0/message/content")
        .and_then(Value::as_str)
        .ok_or_else(|| {
            not(format!(
                "no choices[0].message.content string in {}",
                excerpt(&response.to_string())
            ))
        })?
        .to_string();
    Ok(Completion {
        response,
        content,
        attempts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Read, Write};

    /// A one-connection-at-a-time HTTP server on 127.0.0.1 answering each request with the next of
    /// `answers` (status, body); returns its base URL.
    fn serve(answers: Vec<(u16, String)>) -> String {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let url = format!("http://{}", listener.local_addr().unwrap());
        std::thread::spawn(move || {
            for (status, body) in answers {
                let (mut s, _) = listener.accept().unwrap();
                let mut buf = vec![0u8; 1 << 16];
                let mut got = Vec::new();
                // Read the head and the whole body (Content-Length) before answering.
                loop {
                    let n = s.read(&mut buf).unwrap();
                    got.extend_from_slice(&buf[..n]);
                    let text = String::from_utf8_lossy(&got).to_string();
                    if let Some(head_end) = text.find("\r\n\r\n") {
                        let length: usize = text[..head_end]
                            .lines()
                            .find_map(|l| {
                                let (k, v) = l.split_once(':')?;
                                k.eq_ignore_ascii_case("content-length")
                                    .then(|| v.trim().parse().ok())?
                            })
                            .unwrap_or(0);
                        if got.len() >= head_end + 4 + length {
                            break;
                        }
                    }
                    if n == 0 {
                        break;
                    }
                }
                let reply = format!(
                    "HTTP/1.1 {status} X\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                    body.len()
                );
                s.write_all(reply.as_bytes()).unwrap();
            }
        });
        url
    }

    fn options(url: &str) -> ClientOptions {
        ClientOptions {
            endpoint: url.into(),
            api_key: Some("k".into()),
            timeout_s: 5.0,
            connection_retries: 2,
            backoff_s: 0.01,
        }
    }

    #[test]
    fn server_errors_are_retried_and_client_errors_are_not() {
        let ok = r#"{"choices":[{"message":{"role":"assistant","content":"{}"}}]}"#.to_string();
        let url = serve(vec![(503, "busy".into()), (200, ok)]);
        let c = chat(&options(&url), &serde_json::json!({})).unwrap();
        assert_eq!((c.content.as_str(), c.attempts), ("{}", 2));
        let url = serve(vec![(400, "bad model".into())]);
        let e = chat(&options(&url), &serde_json::json!({})).unwrap_err();
        assert!(
            matches!(&e, ClientError::Status { status: 400, attempts: 1, body, .. } if body == "bad model"),
            "{e}"
        );
        let url = serve(vec![(200, "<html>".into())]);
        let e = chat(&options(&url), &serde_json::json!({})).unwrap_err();
        assert!(
            e.to_string().contains("not a chat completion: not JSON"),
            "{e}"
        );
    }

    #[test]
    fn a_closed_port_is_unreachable_after_the_retries() {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let url = format!("http://{}", listener.local_addr().unwrap());
        drop(listener);
        let e = chat(&options(&url), &serde_json::json!({})).unwrap_err();
        assert!(
            matches!(e, ClientError::Unreachable { attempts: 3, .. }),
            "{e}"
        );
    }
}
