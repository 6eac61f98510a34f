//! Every core in the page: helper workers, each with its own instance and
//! model, that compute a share of a photo's network passes and tile reranks
//! ([`crate::parallel::Offload`]).
//!
//! The locate worker hands `Localizer.locateWith` a JavaScript pool (see
//! `www/src/helper-pool.js`) with two methods: `ready()`, the helpers ready
//! now, and `submit(kind, context, jobs)`, which posts a batch of byte jobs
//! to them and returns a promise of their byte results in order. A helper
//! worker runs each job with a [`Helper`]. Plain messages, no shared memory:
//! it works on any static server, cross-origin isolated or not.

use js_sys::{Array, Promise, Uint8Array};
use wasm_bindgen::prelude::*;
use wasm_bindgen_futures::JsFuture;

use crate::error::Error;
use crate::features::extractor::Extractor;
use crate::parallel::{JobKind, Offload, OffloadFuture};
use crate::pipeline::localize::OffloadHelper;

use super::js_error;

#[wasm_bindgen]
extern "C" {
    /// The locate worker's pool of helper workers.
    pub type HelperPool;

    /// Helpers ready to take jobs now.
    #[wasm_bindgen(method)]
    fn ready(this: &HelperPool) -> u32;

    /// Posts `jobs` of `kind` sharing `context`; a promise of an array of
    /// `Uint8Array` results, one per job, in order.
    #[wasm_bindgen(method, catch)]
    fn submit(
        this: &HelperPool,
        kind: &str,
        context: Uint8Array,
        jobs: Array,
    ) -> Result<Promise, JsValue>;
}

/// [`HelperPool`] as the pipeline's [`Offload`].
pub(super) struct JsOffload(pub(super) HelperPool);

fn pool_error(what: &str, e: &JsValue) -> Error {
    Error::internal("helper workers", format!("{what}: {e:?}"))
}

impl Offload for JsOffload {
    fn helpers(&self) -> usize {
        self.0.ready() as usize
    }

    fn submit(&self, kind: JobKind, context: Vec<u8>, jobs: Vec<Vec<u8>>) -> OffloadFuture<'_> {
        let array: Array = jobs.iter().map(|j| Uint8Array::from(j.as_slice())).collect();
        let promise = self.0.submit(kind.name(), Uint8Array::from(context.as_slice()), array);
        Box::pin(async move {
            let promise = promise.map_err(|e| pool_error("submit", &e))?;
            let results = JsFuture::from(promise).await.map_err(|e| pool_error("batch", &e))?;
            let results: Array = results.dyn_into().map_err(|e| pool_error("results", &e))?;
            if results.length() as usize != jobs.len() {
                return Err(Error::internal("helper workers", "one result per job expected"));
            }
            results
                .iter()
                .map(|r| {
                    r.dyn_into::<Uint8Array>()
                        .map(|a| a.to_vec())
                        .map_err(|e| pool_error("a result", &e))
                })
                .collect()
        })
    }
}

/// One helper worker's engine: the network, and the batch it works on.
#[wasm_bindgen]
pub struct Helper {
    inner: OffloadHelper,
    /// The current batch: `(kind, id, context)`.
    batch: Option<(JobKind, u64, Vec<u8>)>,
}

#[wasm_bindgen]
impl Helper {
    /// Loads the ONNX model (the locate worker's own bytes).
    #[wasm_bindgen(constructor)]
    pub fn new(model: &[u8]) -> Result<Helper, JsError> {
        let extractor = Extractor::from_onnx_bytes(model, "skyloc").map_err(|e| js_error(&e))?;
        Ok(Helper { inner: OffloadHelper::new(extractor), batch: None })
    }

    /// Starts batch `batch` of jobs of `kind` (`"network"` or `"score"`)
    /// that share the bytes `context`.
    pub fn begin(&mut self, kind: &str, batch: f64, context: Vec<u8>) -> Result<(), JsError> {
        let kind = JobKind::from_name(kind)
            .ok_or_else(|| js_error(&Error::bad_input("helper job", format!("kind {kind:?}"))))?;
        self.batch = Some((kind, batch as u64, context));
        Ok(())
    }

    /// Runs one job of the current batch; its encoded result.
    pub fn run(&mut self, job: &[u8]) -> Result<Vec<u8>, JsError> {
        let Some((kind, batch, context)) = &self.batch else {
            return Err(js_error(&Error::internal("helper job", "no batch was begun")));
        };
        self.inner.run(*kind, *batch, context, job).map_err(|e| js_error(&e))
    }
}
