//! fdi swaps at run time: a candidate spawns, warms up on live samples beside the selected fdi,
//! and is switched in at a tick boundary; or the swap is refused with a reason. Swaps come from
//! the scenario or from `supervisor ctl` requests.

use super::finalize::RING;
use super::{Ports, Session};
use ipc_types::{validate, ControlResponse, FdiSample, DT, NO_TICK};
use report::metrics::{SwapRecord, SwapRefusal};
use std::time::Instant;

/// Longest warm-up before a swap is abandoned.
const WARMUP_TIMEOUT_TICKS: u64 = 1000;

/// Status codes of a [`ControlResponse`].
const DONE: u32 = 0;
const REFUSED: u32 = 1;
const UNDER_WAY: u32 = 2;

/// A swap under way: the candidate warms up on live samples beside the selected fdi.
pub(super) struct Swap {
    to: String,
    from: String,
    request_id: Option<u64>,
    spawned: Instant,
    /// First tick the candidate's outputs count for.
    pub start_tick: u64,
    consecutive_valid: u32,
    /// Tick of the candidate's last valid output in the current run of valid outputs.
    last_valid: Option<u64>,
    /// Ticks of the swap without an output of the selected fdi.
    pub gap_ticks: u64,
    order: validate::TickOrder,
    stale: u32,
    /// When the candidate last published (its spawn until it first does).
    pub heard: Instant,
}

fn respond(p: &Ports, id: u64, status: u32, tick: u64, msg: &str) {
    let _ = p.ctl_resp.send(ControlResponse::new(id, status, tick, msg));
}

impl Session<'_> {
    /// Counts a valid candidate output towards its warm-up; false if the sample is stale and
    /// must not be used.
    pub(super) fn candidate_sample(&mut self, f: &FdiSample) -> bool {
        let Some(sw) = &mut self.swap else {
            return true;
        };
        sw.heard = Instant::now();
        // Warm-up counts on receipt: in realtime the candidate may answer a tick after the
        // supervisor finalized it with the active fdi's output.
        let k = f.header.tick;
        if f.valid == 1 && k >= sw.start_tick {
            sw.consecutive_valid = match sw.last_valid {
                Some(p) if p + 1 == k => sw.consecutive_valid + 1,
                _ => 1,
            };
            sw.last_valid = Some(k);
        } else if f.valid != 1 {
            sw.consecutive_valid = 0;
            sw.last_valid = None;
        }
        if sw.order.accept(k).is_err() {
            sw.stale += 1;
            if sw.stale >= 10 {
                self.fail_swap(&format!(
                    "the candidate publishes stale samples (tick {k} again)"
                ));
            }
            return false;
        }
        true
    }

    /// Scheduled swaps due at simulated time t.
    pub(super) fn scheduled_swaps(&mut self, p: &Ports, t: f64) {
        while self
            .scheduled_swaps
            .first()
            .is_some_and(|s| s.time <= t + 1e-9)
        {
            let s = self.scheduled_swaps.remove(0);
            if let Err(reason) = self.begin_swap(&s.to, None) {
                self.refuse(p, None, &s.to, &reason);
            }
        }
    }

    /// Starts a swap or says why not.
    fn begin_swap(&mut self, to: &str, request_id: Option<u64>) -> Result<(), String> {
        if let Some(sw) = &self.swap {
            return Err(format!("a swap to '{}' is under way", sw.to));
        }
        if !self.opts.config.fdi.variants.contains_key(to) {
            return Err(format!(
                "unknown fdi variant '{to}' (configured: {})",
                self.opts.config.variant_names()
            ));
        }
        let from = match &self.children.fdi {
            Some(f) if f.variant == to => return Err(format!("'{to}' is already active")),
            Some(f) => f.variant.clone(),
            None => return Err("no fdi is running to swap from".into()),
        };
        let cand = self
            .launcher
            .spawn_fdi(to)
            .map_err(|e| format!("the candidate cannot start: {e:#}"))?;
        self.children.candidate = Some(cand);
        self.m.swap_windows.any = true;
        self.swap = Some(Swap {
            to: to.to_string(),
            from,
            request_id,
            spawned: Instant::now(),
            start_tick: self.ticks.next + 1,
            consecutive_valid: 0,
            last_valid: None,
            gap_ticks: 0,
            order: validate::TickOrder::default(),
            stale: 0,
            heard: Instant::now(),
        });
        Ok(())
    }

    /// After finalizing `tick`: abandons a warm-up that takes too long, or switches once the
    /// candidate has given `warmup_ticks` valid outputs in a row and keeps up.
    pub(super) fn swap_progress(&mut self, p: &Ports, tick: u64) -> anyhow::Result<()> {
        let warmup = self.opts.config.fdi.warmup_ticks.max(1);
        let Some(sw) = &mut self.swap else {
            return Ok(());
        };
        if tick < sw.start_tick {
            return Ok(());
        }
        if tick - sw.start_tick > WARMUP_TIMEOUT_TICKS {
            let msg = format!(
                "the candidate gave no {warmup} valid outputs in a row within {} s",
                WARMUP_TIMEOUT_TICKS as f64 * DT
            );
            self.fail_swap(&msg);
            return Ok(());
        }
        // Keeping up: its last valid output at most two ticks behind the tick being finalized.
        if sw.consecutive_valid < warmup || sw.last_valid.is_none_or(|l| l + 2 < tick) {
            return Ok(());
        }
        self.switch(p, tick);
        Ok(())
    }

    /// Switches at this tick boundary: from tick + 1 on, the candidate's outputs are used.
    fn switch(&mut self, p: &Ports, tick: u64) {
        let sw = self.swap.take().expect("swap under way");
        let cand = self.children.candidate.take().expect("candidate running");
        if let Some(mut old) = self.children.fdi.replace(cand) {
            old.proc.signal(libc::SIGTERM);
            old.proc.started = Instant::now(); // retire clock
            self.retiring.push(old.proc);
        }
        for k in tick + 1..tick + RING as u64 {
            let s = &mut self.ticks.ring[k as usize % RING];
            if s.tick == k {
                s.fdi.active = s.fdi.candidate.take();
            }
        }
        self.ftc.fdi_swapped();
        self.m.swap_windows.ended(tick);
        self.last_alarm = false;
        self.watch.last_seen.fdi = Instant::now();
        let duration_ms = sw.spawned.elapsed().as_secs_f64() * 1e3;
        self.report.fdi_swaps.push(SwapRecord {
            tick: tick + 1,
            from: sw.from.clone(),
            to: sw.to.clone(),
            duration_ms,
            gap_ticks: sw.gap_ticks,
        });
        if let Some(id) = sw.request_id {
            let msg = format!(
                "swapped from {} to {} at tick {} after {duration_ms:.0} ms",
                sw.from,
                sw.to,
                tick + 1
            );
            respond(p, id, DONE, tick + 1, &msg);
        }
    }

    /// Abandons the swap under way: the candidate is killed and the refusal recorded (and
    /// answered at the next loop, if it was requested).
    pub(super) fn fail_swap(&mut self, reason: &str) {
        let Some(sw) = self.swap.take() else { return };
        self.m.swap_windows.ended(self.ticks.next);
        if let Some(mut c) = self.children.candidate.take() {
            c.proc.signal(libc::SIGKILL);
            c.proc.started = Instant::now();
            let _ = c.proc.poll_exit();
            self.retiring.push(c.proc);
        }
        self.report.fdi_swap_refusals.push(SwapRefusal {
            tick: self.ticks.next,
            to: sw.to.clone(),
            reason: reason.to_string(),
        });
        if let Some(id) = sw.request_id {
            self.pending_responses.push((id, reason.to_string()));
        }
    }

    fn refuse(&mut self, p: &Ports, id: Option<u64>, to: &str, reason: &str) {
        self.report.fdi_swap_refusals.push(SwapRefusal {
            tick: self.ticks.next,
            to: to.to_string(),
            reason: reason.to_string(),
        });
        if let Some(id) = id {
            respond(p, id, REFUSED, NO_TICK, reason);
        }
    }

    /// Answers abandoned swaps and serves `supervisor ctl` requests.
    pub(super) fn control_requests(&mut self, p: &Ports) {
        for (id, reason) in std::mem::take(&mut self.pending_responses) {
            respond(p, id, REFUSED, NO_TICK, &reason);
        }
        while let Ok(Some(r)) = p.ctl_req.receive() {
            let r = *r;
            if r.header.layout_version != ipc_types::LAYOUT_VERSION {
                self.m.rejected += 1;
                continue;
            }
            let Some(name) = r.name().map(str::to_string) else {
                self.refuse(p, Some(r.request_id), "?", "the variant name is not UTF-8");
                continue;
            };
            if r.kind != 1 {
                self.refuse(p, Some(r.request_id), &name, "unknown request kind");
                continue;
            }
            match self.begin_swap(&name, Some(r.request_id)) {
                Ok(()) => {
                    let msg = format!("warming up '{name}'");
                    respond(p, r.request_id, UNDER_WAY, NO_TICK, &msg);
                }
                Err(reason) => self.refuse(p, Some(r.request_id), &name, &reason),
            }
        }
    }
}
