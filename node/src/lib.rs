//! The runtime every process of the stack stands on: the iceoryx2 [`bus`] (one node, typed
//! publish-and-wake outlets and subscribe-and-listen inlets), the arguments every process takes
//! ([`cli`]), real-time set-up with its fall-backs ([`rt`]), termination [`signals`], the
//! CLOCK_MONOTONIC [`time`] base and absolute-deadline sleeps, child processes ([`spawn`]) and
//! per-process CPU and memory from /proc ([`procstat`]), the start-up wait for peers
//! ([`startup`]), and which URDF robot an n-joint process drives ([`robot_args`]).
//!
//! It knows the wire contract (`ipc-types`) and how to load a robot model, but nothing of the
//! control law or the diagnosis: a new process of the stack is a loop over these pieces and its
//! own step function.

pub mod bus;
pub mod cli;
pub mod futex_event;
pub mod procstat;
pub mod robot_args;
pub mod rt;
pub mod sample_ports;
pub mod signals;
pub mod spawn;
pub mod startup;
pub mod time;
pub mod wake;
