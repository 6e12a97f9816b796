//! The `Renderer` component: the headless plot renderer, created on the
//! first plot and kept warm. Its lock is held while the device is created
//! (once) and to clone the handle; rendering runs outside it.

use std::sync::{Arc, Mutex};

use crate::error::ConsoleError;
use crate::sync::lock;

type Slot = Option<Result<Arc<ilc_plot::Renderer>, String>>;

#[derive(Default)]
pub struct Renderer {
    /// `Err` says why this machine has none.
    slot: Mutex<Slot>,
}

impl Renderer {
    /// The warm renderer (created on first use).
    pub fn get(&self) -> Result<Arc<ilc_plot::Renderer>, ConsoleError> {
        let mut r = lock(&self.slot);
        let made = r.get_or_insert_with(|| ilc_plot::Renderer::new().map(Arc::new).map_err(|e| e.to_string()));
        match made {
            Ok(renderer) => Ok(renderer.clone()),
            Err(e) => Err(ConsoleError::Unavailable(e.clone())),
        }
    }

    /// `fig` as a PNG stamped with its dpi.
    pub fn png(&self, fig: &ilc_plot::Figure) -> Result<Vec<u8>, ConsoleError> {
        let img = self
            .get()?
            .render(fig)
            .map_err(|e| ConsoleError::Unavailable(e.to_string()))?;
        Ok(img.to_png(fig.dpi))
    }
}
