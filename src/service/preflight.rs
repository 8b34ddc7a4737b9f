//! The host half of `graspd doctor`: checks a lab runs before the first motion, each a
//! [`Check`] with a verdict, what was found and how to fix it.
//!
//! What is checked and why (Franka's FCI requirements, `docs/lab-setup.md`):
//! - **PREEMPT_RT kernel**: `/sys/kernel/realtime` reads `1` (libfranka's own test); the
//!   robot drops a command unless round trip + loop + robot time stay under 1 ms.
//! - **CPU governor**: `performance` on the control core (Franka: "disable CPU frequency
//!   scaling"); `/sys/devices/system/cpu/cpuN/cpufreq/scaling_governor`.
//! - **Isolated cores vs placement**: the control core (`control.realtime.core`) should be
//!   in `/sys/devices/system/cpu/isolated` (`isolcpus=`), no other stage may be pinned to
//!   it, and the process's own CPU affinity (what systemd's `CPUAffinity=` sets) must not
//!   lie entirely inside the isolated cores: unpinned stages (capture, decoding, YOLO)
//!   would then run on the isolated cores beside the loop, where the scheduler does not
//!   balance load.
//! - **rtprio / memlock limits** of the current user (`getrlimit`): `RLIMIT_RTPRIO` at
//!   least `control.realtime.priority`, `RLIMIT_MEMLOCK` unlimited when
//!   `control.realtime.lock_memory` (shell runs of `teach` and `calibrate record` need
//!   them; the systemd unit sets its own).
//! - **Franka's ping test** (`ping -i 0.001 -D -c 10000 -s 1200 ROBOT`): no packet lost and
//!   the largest round trip under 1 ms (fail otherwise); above 0.7 ms is a warning, since
//!   the loop itself needs about 0.3 ms of the 1 ms.
//!
//! A real-time problem is a failure when the config needs real time (the Franka backend,
//! or `control.realtime.require_realtime`), a warning otherwise. The facts are read once
//! ([`HostFacts::read`]) and judged by pure functions, so the judging is tested with made-up
//! facts.

use std::fmt;

use crate::control::config::RealtimeConfig;

/// What the host must give the configuration (built from the whole file by
/// `config::Config::host_needs`): whether it needs real time, the control loop's
/// real-time settings, and the cores the other stages are pinned to.
#[derive(Debug, Clone)]
pub struct HostNeeds {
    /// The Franka backend or `control.realtime.require_realtime`: real-time problems fail.
    pub realtime_required: bool,
    /// `[control.realtime]`.
    pub realtime: RealtimeConfig,
    /// `[threads]`: each non-control stage's name and the core it is pinned to.
    pub stage_cores: Vec<(&'static str, Option<usize>)>,
}

/// How a check came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Fine.
    Pass,
    /// Works, but not as it should for a real robot.
    Warn,
    /// Must be fixed before the first motion.
    Fail,
}

impl Verdict {
    /// `PASS`, `WARN` or `FAIL`.
    pub fn label(self) -> &'static str {
        match self {
            Verdict::Pass => "PASS",
            Verdict::Warn => "WARN",
            Verdict::Fail => "FAIL",
        }
    }
}

/// One line of the report.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Check {
    /// Short name (`preempt_rt`, `cpu_governor`, `camera top`, …).
    pub name: String,
    /// The verdict.
    pub verdict: Verdict,
    /// What was found.
    pub detail: String,
    /// How to fix it (empty for a pass).
    pub fix: String,
}

impl Check {
    /// A check that passed.
    pub fn pass(name: impl Into<String>, detail: impl Into<String>) -> Self {
        Check {
            name: name.into(),
            verdict: Verdict::Pass,
            detail: detail.into(),
            fix: String::new(),
        }
    }

    /// A check with a problem (`verdict` Warn or Fail) and its fix.
    pub fn problem(
        name: impl Into<String>,
        verdict: Verdict,
        detail: impl Into<String>,
        fix: impl Into<String>,
    ) -> Self {
        Check {
            name: name.into(),
            verdict,
            detail: detail.into(),
            fix: fix.into(),
        }
    }
}

impl fmt::Display for Check {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}: {}", self.verdict.label(), self.name, self.detail)?;
        if !self.fix.is_empty() {
            write!(f, "\n     fix: {}", self.fix)?;
        }
        Ok(())
    }
}

/// A resource limit (soft, hard); `None` = unlimited.
pub type Limit = (Option<u64>, Option<u64>);

/// What the host says about itself.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HostFacts {
    /// `/sys/kernel/realtime`, trimmed; `None` when the file does not exist.
    pub realtime: Option<String>,
    /// `/proc/sys/kernel/version` (`#1 SMP PREEMPT_RT …`), trimmed.
    pub kernel_version: String,
    /// The control core's `scaling_governor`; `None` without cpufreq.
    pub control_core_governor: Option<String>,
    /// `/sys/devices/system/cpu/isolated` as a list of cores.
    pub isolated: Vec<usize>,
    /// The cores this process may run on (`sched_getaffinity`).
    pub affinity: Vec<usize>,
    /// `RLIMIT_RTPRIO`.
    pub rtprio: Limit,
    /// `RLIMIT_MEMLOCK` (bytes).
    pub memlock: Limit,
}

fn read_trimmed(path: &str) -> Option<String> {
    std::fs::read_to_string(path)
        .ok()
        .map(|s| s.trim().to_string())
}

fn rlimit(resource: libc::__rlimit_resource_t) -> Limit {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes the struct we pass.
    if unsafe { libc::getrlimit(resource, &mut r) } != 0 {
        return (Some(0), Some(0));
    }
    let v = |x: libc::rlim_t| (x != libc::RLIM_INFINITY).then_some(x);
    (v(r.rlim_cur), v(r.rlim_max))
}

fn affinity() -> Vec<usize> {
    // SAFETY: cpu_set_t is plain old data; sched_getaffinity fills it.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: pid 0 = this thread; the size is the struct's.
    let rc =
        unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if rc != 0 {
        return Vec::new();
    }
    // SAFETY: CPU_ISSET reads the set within its size.
    (0..libc::CPU_SETSIZE as usize)
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect()
}

impl HostFacts {
    /// Reads the facts of this host, for the control core `control_core`.
    pub fn read(control_core: Option<usize>) -> Self {
        let core = control_core.unwrap_or(0);
        HostFacts {
            realtime: read_trimmed("/sys/kernel/realtime"),
            kernel_version: read_trimmed("/proc/sys/kernel/version").unwrap_or_default(),
            control_core_governor: read_trimmed(&format!(
                "/sys/devices/system/cpu/cpu{core}/cpufreq/scaling_governor"
            )),
            isolated: read_trimmed("/sys/devices/system/cpu/isolated")
                .map(|s| parse_cpu_list(&s))
                .unwrap_or_default(),
            affinity: affinity(),
            rtprio: rlimit(libc::RLIMIT_RTPRIO),
            memlock: rlimit(libc::RLIMIT_MEMLOCK),
        }
    }
}

/// Parses a kernel CPU list (`2-3,5`); unparsable parts are skipped.
pub fn parse_cpu_list(text: &str) -> Vec<usize> {
    let mut cores = Vec::new();
    for part in text.trim().split(',').filter(|p| !p.is_empty()) {
        match part.split_once('-') {
            Some((a, b)) => {
                if let (Ok(a), Ok(b)) = (a.trim().parse::<usize>(), b.trim().parse::<usize>()) {
                    cores.extend(a..=b);
                }
            }
            None => {
                if let Ok(c) = part.trim().parse() {
                    cores.push(c);
                }
            }
        }
    }
    cores
}

fn limit_text(l: Option<u64>) -> String {
    l.map_or("unlimited".into(), |v| v.to_string())
}

/// The host checks for what the configuration `needs`, judged on `facts`.
pub fn host_checks(facts: &HostFacts, needs: &HostNeeds) -> Vec<Check> {
    let bad = if needs.realtime_required {
        Verdict::Fail
    } else {
        Verdict::Warn
    };
    let rt = &needs.realtime;
    let mut checks = Vec::new();

    checks.push(match facts.realtime.as_deref() {
        Some("1") => Check::pass(
            "preempt_rt",
            format!("/sys/kernel/realtime = 1 ({})", facts.kernel_version),
        ),
        found => Check::problem(
            "preempt_rt",
            bad,
            format!(
                "not a PREEMPT_RT kernel: /sys/kernel/realtime {} (kernel {})",
                found.map_or("does not exist".to_string(), |v| format!("= {v}")),
                facts.kernel_version
            ),
            "install and boot a PREEMPT_RT kernel (Debian: linux-image-rt-amd64), see \
             docs/lab-setup.md \"Real-time kernel\"",
        ),
    });

    let core = rt.core.unwrap_or(0);
    checks.push(match facts.control_core_governor.as_deref() {
        Some("performance") => Check::pass(
            "cpu_governor",
            format!("core {core} runs the performance governor"),
        ),
        Some(g) => Check::problem(
            "cpu_governor",
            bad,
            format!("core {core} runs the `{g}` governor: its clock changes under load"),
            "set the performance governor (cpupower frequency-set -g performance, or \
             GOVERNOR=performance in /etc/default/cpufrequtils), see docs/lab-setup.md",
        ),
        None => Check::problem(
            "cpu_governor",
            Verdict::Warn,
            format!("core {core} has no cpufreq governor to read (a VM, or cpufreq disabled)"),
            "on the lab PC check the BIOS: disable frequency scaling (SpeedStep/Cool'n'Quiet) \
             if cpufreq is off",
        ),
    });

    checks.push(placement_check(facts, needs, bad));

    let prio_needed = u64::from(rt.priority);
    checks.push(match facts.rtprio.0 {
        Some(p) if p < prio_needed => Check::problem(
            "rtprio_limit",
            bad,
            format!(
                "RLIMIT_RTPRIO of this user is {p} (hard {}), below control.realtime.priority \
                 = {prio_needed}",
                limit_text(facts.rtprio.1)
            ),
            "add the user to the `realtime` group with `@realtime - rtprio 99` in \
             /etc/security/limits.d/99-realtime.conf and log in again (docs/lab-setup.md); \
             the systemd unit sets LimitRTPRIO itself",
        ),
        soft => Check::pass(
            "rtprio_limit",
            format!("RLIMIT_RTPRIO = {} (≥ {prio_needed})", limit_text(soft)),
        ),
    });
    checks.push(match facts.memlock.0 {
        Some(m) if rt.lock_memory => Check::problem(
            "memlock_limit",
            bad,
            format!(
                "RLIMIT_MEMLOCK of this user is {m} bytes (hard {}): mlockall for \
                 control.realtime.lock_memory needs unlimited",
                limit_text(facts.memlock.1)
            ),
            "`@realtime - memlock unlimited` in /etc/security/limits.d/99-realtime.conf \
             and log in again (docs/lab-setup.md); the systemd unit sets LimitMEMLOCK itself",
        ),
        soft => Check::pass(
            "memlock_limit",
            format!("RLIMIT_MEMLOCK = {}", limit_text(soft)),
        ),
    });
    checks
}

fn placement_check(facts: &HostFacts, needs: &HostNeeds, bad: Verdict) -> Check {
    let name = "core_placement";
    let Some(core) = needs.realtime.core else {
        return Check::problem(
            name,
            bad,
            "control.realtime.core is not set: the loop may run on any core",
            "pin the control thread to an isolated core (control.realtime.core, isolcpus=)",
        );
    };
    let pinned_beside: Vec<&str> = needs
        .stage_cores
        .iter()
        .filter(|(_, c)| *c == Some(core))
        .map(|(n, _)| *n)
        .collect();
    if !pinned_beside.is_empty() {
        return Check::problem(
            name,
            Verdict::Fail,
            format!(
                "[threads] pins {} to core {core}, the control loop's core",
                pinned_beside.join(", ")
            ),
            "move those stages to other cores, or leave them unpinned",
        );
    }
    if !facts.isolated.contains(&core) {
        return Check::problem(
            name,
            bad,
            format!(
                "the control core {core} is not isolated (isolated cores: {:?}): other \
                 processes share it",
                facts.isolated
            ),
            format!(
                "add isolcpus={core} (and nohz_full={core}) to the kernel command line, see \
                 docs/lab-setup.md"
            ),
        );
    }
    let outside: Vec<usize> = facts
        .affinity
        .iter()
        .copied()
        .filter(|c| !facts.isolated.contains(c))
        .collect();
    if outside.is_empty() {
        return Check::problem(
            name,
            Verdict::Fail,
            format!(
                "this process may only run on the isolated cores {:?}: the unpinned stages \
                 (capture, decoding, YOLO) would share them with the loop, without load \
                 balancing",
                facts.affinity
            ),
            "give the service the non-isolated cores too (CPUAffinity= must include \
             them) and pin only the control thread to the isolated core",
        );
    }
    Check::pass(
        name,
        format!("control core {core} is isolated; the other stages run on {outside:?}"),
    )
}

/// The summary of a `ping` run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PingSummary {
    /// Packets sent.
    pub transmitted: u64,
    /// Packets answered.
    pub received: u64,
    /// Mean round trip (ms).
    pub avg_ms: f64,
    /// Largest round trip (ms).
    pub max_ms: f64,
}

/// Parses iputils ping's summary (`N packets transmitted, M received, …` and
/// `rtt min/avg/max/mdev = a/b/c/d ms`).
pub fn parse_ping_summary(output: &str) -> Option<PingSummary> {
    let counts = output.lines().find(|l| l.contains("packets transmitted"))?;
    let mut numbers = counts
        .split(',')
        .filter_map(|part| part.split_whitespace().next()?.parse::<u64>().ok());
    let transmitted = numbers.next()?;
    let received = numbers.next()?;
    let (avg_ms, max_ms) = match output.lines().find(|l| l.contains("min/avg/max")) {
        Some(rtt) => {
            let values = rtt.split('=').nth(1)?.split_whitespace().next()?;
            let v: Vec<f64> = values.split('/').filter_map(|x| x.parse().ok()).collect();
            (*v.get(1)?, *v.get(2)?)
        }
        // Nothing came back: no round-trip line.
        None => (f64::NAN, f64::NAN),
    };
    Some(PingSummary {
        transmitted,
        received,
        avg_ms,
        max_ms,
    })
}

/// Largest round trip (ms) beyond which the ping test fails: Franka's 1 ms cycle.
pub const PING_FAIL_MS: f64 = 1.0;
/// Largest round trip (ms) beyond which it warns: 1 ms less the ~0.3 ms the loop needs.
pub const PING_WARN_MS: f64 = 0.7;

/// Judges a ping run to the robot (see the module docs).
pub fn ping_check(address: &str, s: &PingSummary) -> Check {
    let name = "network_ping";
    let lost = s.transmitted.saturating_sub(s.received);
    let detail = format!(
        "{} of {} packets of 1200 bytes answered, round trip avg {:.3} ms, max {:.3} ms",
        s.received, s.transmitted, s.avg_ms, s.max_ms
    );
    let fix = format!(
        "connect the PC straight to the control box's LAN port (no switch), use a wired \
         NIC without power saving, and repeat `sudo ping -i 0.001 -D -c 10000 -s 1200 \
         {address}` (docs/lab-setup.md, \"Network test\")"
    );
    if lost > 0 || s.max_ms.is_nan() || s.max_ms >= PING_FAIL_MS {
        Check::problem(name, Verdict::Fail, format!("{detail}: {lost} lost"), fix)
    } else if s.max_ms > PING_WARN_MS {
        Check::problem(
            name,
            Verdict::Warn,
            format!("{detail}: leaves less than the ~0.3 ms the control loop needs"),
            fix,
        )
    } else {
        Check::pass(name, detail)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rt_host() -> HostFacts {
        HostFacts {
            realtime: Some("1".into()),
            kernel_version: "#1 SMP PREEMPT_RT Debian 6.1.0-rt".into(),
            control_core_governor: Some("performance".into()),
            isolated: vec![3],
            affinity: vec![0, 1, 2, 3],
            rtprio: (Some(99), Some(99)),
            memlock: (None, None),
        }
    }

    fn lab() -> HostNeeds {
        crate::config::Config::load(std::path::Path::new("config/lab.toml"))
            .expect("lab.toml")
            .host_needs()
    }

    fn verdicts(checks: &[Check]) -> Vec<(&str, Verdict)> {
        checks
            .iter()
            .map(|c| (c.name.as_str(), c.verdict))
            .collect()
    }

    #[test]
    fn a_prepared_lab_pc_passes_every_host_check() {
        let checks = host_checks(&rt_host(), &lab());
        assert!(
            checks.iter().all(|c| c.verdict == Verdict::Pass),
            "{checks:#?}"
        );
        assert_eq!(checks.len(), 5);
    }

    #[test]
    fn an_ordinary_pc_fails_each_real_time_check_by_name() {
        let plain = HostFacts {
            realtime: None,
            kernel_version: "#1 SMP PREEMPT_DYNAMIC Debian 6.1.0".into(),
            control_core_governor: Some("powersave".into()),
            isolated: vec![],
            affinity: vec![0, 1],
            rtprio: (Some(0), Some(0)),
            memlock: (Some(8 << 20), Some(8 << 20)),
        };
        let checks = host_checks(&plain, &lab());
        assert_eq!(
            verdicts(&checks),
            [
                ("preempt_rt", Verdict::Fail),
                ("cpu_governor", Verdict::Fail),
                ("core_placement", Verdict::Fail),
                ("rtprio_limit", Verdict::Fail),
                ("memlock_limit", Verdict::Fail),
            ]
        );
        assert!(checks[0].detail.contains("does not exist"), "{}", checks[0]);
        assert!(checks[3].fix.contains("realtime"), "{}", checks[3]);
        // The sim config needs no real time: the same host only warns.
        let sim = crate::config::Config::embedded_sim()
            .expect("sim config")
            .host_needs();
        let checks = host_checks(&plain, &sim);
        assert!(
            checks.iter().all(|c| c.verdict != Verdict::Fail),
            "{checks:#?}"
        );
    }

    #[test]
    fn isolating_every_core_of_the_service_is_a_failure() {
        // isolcpus=2-3 with CPUAffinity=2 3: everything runs on the loop's cores.
        let host = HostFacts {
            isolated: vec![2, 3],
            affinity: vec![2, 3],
            ..rt_host()
        };
        let c = placement_check(&host, &lab(), Verdict::Fail);
        assert_eq!(c.verdict, Verdict::Fail, "{c}");
        assert!(c.detail.contains("YOLO"), "{c}");
        let mut pinned =
            crate::config::Config::load(std::path::Path::new("config/lab.toml")).expect("lab.toml");
        pinned.threads.inference.core = Some(3);
        let c = placement_check(&rt_host(), &pinned.host_needs(), Verdict::Fail);
        assert!(c.detail.contains("inference"), "{c}");
    }

    #[test]
    fn cpu_lists_parse() {
        assert_eq!(parse_cpu_list("2-3,5\n"), [2, 3, 5]);
        assert_eq!(parse_cpu_list(""), Vec::<usize>::new());
        assert_eq!(parse_cpu_list("0,x,4-"), [0]);
    }

    #[test]
    fn ping_summaries_are_judged_by_loss_and_the_largest_round_trip() {
        let good = "--- 172.16.0.2 ping statistics ---\n\
                    10000 packets transmitted, 10000 received, 0% packet loss, time 10012ms\n\
                    rtt min/avg/max/mdev = 0.147/0.240/0.502/0.038 ms\n";
        let s = parse_ping_summary(good).expect("summary");
        assert_eq!((s.transmitted, s.received), (10_000, 10_000));
        assert!((s.max_ms - 0.502).abs() < 1e-12);
        assert_eq!(ping_check("172.16.0.2", &s).verdict, Verdict::Pass);
        let slow = PingSummary { max_ms: 0.85, ..s };
        assert_eq!(ping_check("172.16.0.2", &slow).verdict, Verdict::Warn);
        let lossy = PingSummary {
            received: 9_990,
            ..s
        };
        let c = ping_check("172.16.0.2", &lossy);
        assert_eq!(c.verdict, Verdict::Fail);
        assert!(c.detail.contains("10 lost"), "{c}");
        let none = "5 packets transmitted, 0 received, +5 errors, 100% packet loss\n";
        let s = parse_ping_summary(none).expect("summary");
        assert_eq!(ping_check("x", &s).verdict, Verdict::Fail);
        assert!(parse_ping_summary("ping: unknown host").is_none());
    }
}
