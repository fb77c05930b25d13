//! Range checks of a parsed launch file: every error names the file, the
//! joint and the key.

use super::*;

impl Launch {
    /// Check every range; the first problem found is returned.
    pub fn validate(&self, file: &str) -> Result<(), LaunchError> {
        let fail = |joint: Option<usize>, key: &str, message: String| LaunchError {
            file: file.to_string(),
            joint,
            key: key.to_string(),
            message,
        };
        let r = &self.run;
        if !(r.duration >= 0.0 && r.duration.is_finite()) {
            return Err(fail(
                None,
                "run.duration",
                format!("must be positive (s), or 0 to run until `neuromesh ctl stop`, got {}", r.duration),
            ));
        }
        let positive = [("run.period", r.period), ("run.watchdog", r.watchdog)];
        for (key, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return Err(fail(None, key, format!("must be positive and finite, got {v}")));
            }
        }
        if !(r.deadline > 0.0 && r.deadline <= 1.0) {
            return Err(fail(None, "run.deadline", format!("must be in (0, 1] of the period, got {}", r.deadline)));
        }
        if r.substeps == 0 {
            return Err(fail(None, "run.substeps", "must be at least 1".into()));
        }
        if !(r.handback_step > 0.0 && r.handback_step <= 1.0) {
            return Err(fail(
                None,
                "run.handback_step",
                format!("must be in (0, 1] of the limit, got {}", r.handback_step),
            ));
        }
        if r.rt_priority > 99 {
            return Err(fail(None, "run.rt_priority", format!("must be 0 (off) to 99, got {}", r.rt_priority)));
        }
        if !(r.spin_us >= 0.0 && r.spin_us < r.period * 1e6) {
            return Err(fail(
                None,
                "run.spin_us",
                format!("must be 0 or more and less than the period ({} µs), got {}", r.period * 1e6, r.spin_us),
            ));
        }
        if let Some(c) = r.affinity.iter().find(|&&c| c >= 1024) {
            return Err(fail(None, "run.affinity", format!("CPU {c} is out of range (0–1023)")));
        }
        if !(r.snapshot_period > 0.0 && r.snapshot_period.is_finite()) {
            return Err(fail(None, "run.snapshot_period", format!("must be positive, got {}", r.snapshot_period)));
        }
        let restarts = [
            ("supervise.joints", Some(self.supervise.joints)),
            ("supervise.reference", Some(self.supervise.reference)),
        ];
        let joint_restarts = self.joint.iter().enumerate().map(|(j, s)| (j, s.restart));
        for (key, r) in restarts.into_iter().chain(joint_restarts.map(|(_, r)| ("restart", r))) {
            if let Some(r) = r {
                if !(r.backoff >= 0.0 && r.max_backoff >= r.backoff && r.max_backoff.is_finite()) {
                    return Err(fail(
                        None,
                        key,
                        format!("need 0 <= backoff <= max_backoff, got {} and {}", r.backoff, r.max_backoff),
                    ));
                }
            }
        }
        let m = self.supervise.limit_margin;
        if !(m >= 0.0 && m.is_finite()) {
            return Err(fail(None, "supervise.limit_margin", format!("must be finite and >= 0, got {m}")));
        }
        let v = self.supervise.velocity_trip;
        if !(v == 0.0 || (v >= 1.0 && v.is_finite())) {
            return Err(fail(
                None,
                "supervise.velocity_trip",
                format!("must be 0 (off) or at least 1 (a multiple of the robot file's velocity limit), got {v}"),
            ));
        }
        let rs = self.supervise.rejoin_speed;
        if !(0.0..=1.0).contains(&rs) {
            return Err(fail(
                None,
                "supervise.rejoin_speed",
                format!("must be a fraction of the velocity limit in [0, 1] (0: off), got {rs}"),
            ));
        }
        let from = self.supervise.velocity_from;
        if !(from >= 0.0 && from.is_finite()) {
            return Err(fail(None, "supervise.velocity_from", format!("must be a time >= 0 s, got {from}")));
        }
        if let Some((j, l)) = self.robot().link.iter().enumerate().find(|(_, l)| {
            let [lo, hi] = l.position_limits;
            lo.is_finite() && hi.is_finite() && hi - lo <= 2.0 * m
        }) {
            let msg = format!(
                "{m} leaves nothing of joint {}'s range [{}, {}] ({}): the gateway's limits would cross",
                j + 1,
                l.position_limits[0],
                l.position_limits[1],
                l.name
            );
            return Err(fail(None, "supervise.limit_margin", msg));
        }
        let n = self.robot().joints();
        if self.joint.len() != n {
            let msg = format!("robot {} has {n} joints, the file lists {}", self.robot().name, self.joint.len());
            return Err(fail(None, "joint", msg));
        }
        if n > 8 {
            return Err(fail(None, "run.robot", format!("{n} joints: a mesh carries at most 8")));
        }
        if self.plant.q0.len() > n || self.plant.q0.iter().any(|x| !x.is_finite()) {
            return Err(fail(None, "plant.q0", format!("at most {n} finite values, got {:?}", self.plant.q0)));
        }
        self.validate_reference(n).map_err(|(key, msg)| fail(None, &key, msg))?;
        for j in 0..n {
            self.validate_joint(j).map_err(|(key, msg)| fail(Some(j + 1), &key, msg))?;
        }
        self.validate_plant(n).map_err(|(key, msg)| fail(None, &key, msg))?;
        self.validate_disturbances(n).map_err(|(joint, key, msg)| fail(joint, &key, msg))?;
        self.validate_lock(n).map_err(|(key, msg)| fail(None, &key, msg))?;
        self.validate_hosts().map_err(|(joint, key, msg)| fail(joint, &key, msg))?;
        let v = &self.viewer;
        if v.batch == 0 {
            return Err(fail(None, "viewer.batch", "must be at least 1".into()));
        }
        if !(v.arm_rate > 0.0 && v.arm_rate <= 1000.0) {
            return Err(fail(None, "viewer.arm_rate", format!("must be in (0, 1000] Hz, got {}", v.arm_rate)));
        }
        if !(v.display_rate > 0.0 && v.display_rate.is_finite()) {
            return Err(fail(
                None,
                "viewer.display_rate",
                format!("must be a positive rate in Hz, got {}", v.display_rate),
            ));
        }
        if v.serve && v.port == v.web_port {
            return Err(fail(None, "viewer.web_port", format!("must differ from viewer.port ({})", v.port)));
        }
        Ok(())
    }

    /// `[hosts]`, `run.host` and each joint's `host`: every name placed is a
    /// `[hosts]` entry, the gateway's host is named, endpoints are TCP (the
    /// one Zenoh transport built in) and every host but the gateway's can
    /// reach another.
    fn validate_hosts(&self) -> Result<(), (Option<usize>, String, String)> {
        let known = || self.hosts.keys().map(String::as_str).collect::<Vec<_>>().join(", ");
        if self.hosts.is_empty() {
            if let Some(h) = &self.run.host {
                return Err((None, "run.host".into(), format!("{h:?} names a host, but there is no [hosts] table")));
            }
            if let Some((j, h)) = self.joint.iter().enumerate().find_map(|(j, s)| Some((j, s.host.as_ref()?))) {
                return Err((Some(j + 1), "host".into(), format!("{h:?} names a host, but there is no [hosts] table")));
            }
            return Ok(());
        }
        if self.run.wakeup != Wakeup::Futex {
            return Err((
                None,
                "run.wakeup".into(),
                "a mesh across hosts needs the futex wake-up (the bridge carries it)".into(),
            ));
        }
        let Some(gateway) = &self.run.host else {
            return Err((
                None,
                "run.host".into(),
                format!("with [hosts], name the gateway's host (one of {})", known()),
            ));
        };
        if !self.hosts.contains_key(gateway) {
            return Err((None, "run.host".into(), format!("no [hosts.{gateway}]; the hosts are {}", known())));
        }
        for (j, s) in self.joint.iter().enumerate() {
            if let Some(h) = s.host.as_ref().filter(|h| !self.hosts.contains_key(*h)) {
                return Err((Some(j + 1), "host".into(), format!("no [hosts.{h}]; the hosts are {}", known())));
            }
        }
        for (name, h) in &self.hosts {
            let key = |what: &str| format!("hosts.{name}.{what}");
            for (what, list) in [("listen", &h.listen), ("connect", &h.connect)] {
                if let Some(e) = list.iter().find(|e| !valid_tcp_endpoint(e)) {
                    return Err((
                        None,
                        key(what),
                        format!("{e:?}: expected \"tcp/HOST:PORT\" (TCP is the transport built in)"),
                    ));
                }
            }
            if h.listen.is_empty() && h.connect.is_empty() {
                return Err((None, key("connect"), "a host needs an endpoint to listen on or connect to".into()));
            }
        }
        Ok(())
    }

    /// The realism keys: in range, and only on the simulated plant.
    fn validate_external(&self) -> Result<(), (String, String)> {
        let p = &self.plant;
        let Some(e) = &p.external else { return Ok(()) };
        if p.backend != super::Backend::External {
            return Err(("plant.external".into(), "an outside plant needs backend = \"external\"".into()));
        }
        if let Some(t) = e.timeout {
            if !(t > 0.0 && t.is_finite()) {
                return Err(("plant.external.timeout".into(), format!("must be a time > 0 s, got {t}")));
            }
            if t < 2.0 * self.run.period {
                return Err((
                    "plant.external.timeout".into(),
                    format!(
                        "{t} s is under two periods ({} s): a plant's ordinary jitter would stop the run",
                        2.0 * self.run.period
                    ),
                ));
            }
        }
        if !(e.startup_timeout > 0.0 && e.startup_timeout.is_finite()) {
            return Err((
                "plant.external.startup_timeout".into(),
                format!("must be a time > 0 s, got {}", e.startup_timeout),
            ));
        }
        if e.command.first().is_some_and(|c| c.trim().is_empty()) {
            return Err(("plant.external.command".into(), "its first entry must name the program".into()));
        }
        Ok(())
    }

    fn validate_realism(&self) -> Result<(), (String, String)> {
        let p = &self.plant;
        let r = p.realism();
        if p.backend != super::Backend::Sim && !r.is_ideal() {
            return Err((
                "plant".into(),
                "delay_ticks, motor_lag, encoder_noise, torque_ripple, friction_scale and payload act on the \
                 simulated plant only (backend = \"sim\")"
                    .into(),
            ));
        }
        if r.delay_ticks > 1000 {
            return Err(("plant.delay_ticks".into(), format!("must be at most 1000 periods, got {}", r.delay_ticks)));
        }
        let non_negative = [
            ("plant.motor_lag", r.motor_lag),
            ("plant.encoder_noise", r.encoder_noise),
            ("plant.friction_scale", r.friction_scale),
            ("plant.payload", r.payload),
        ];
        for (key, v) in non_negative {
            if !(v >= 0.0 && v.is_finite()) {
                return Err((key.into(), format!("must be finite and >= 0, got {v}")));
            }
        }
        if !(0.0..1.0).contains(&r.torque_ripple) {
            return Err(("plant.torque_ripple".into(), format!("must be in [0, 1), got {}", r.torque_ripple)));
        }
        Ok(())
    }

    /// Every `[[plant.disturbance]]` entry (numbered from 1 in the file's
    /// order, `plant.disturbance[i].key`): its joint exists and is not
    /// locked, its times and magnitude are in range, and it has the keys its
    /// kind needs and no others; only on the simulated plant.
    fn validate_disturbances(&self, n: usize) -> Result<(), (Option<usize>, String, String)> {
        let p = &self.plant;
        if p.backend != super::Backend::Sim && !p.disturbance.is_empty() {
            let msg = "acts on the simulated plant only (backend = \"sim\")".to_string();
            return Err((None, "plant.disturbance".into(), msg));
        }
        let nyquist = 0.5 / self.run.period;
        for (i, d) in p.disturbance.iter().enumerate() {
            let key = |k: &str| format!("plant.disturbance[{}].{k}", i + 1);
            if !(1..=n).contains(&d.joint) {
                return Err((None, key("joint"), format!("must be a joint 1..={n}, got {}", d.joint)));
            }
            let err = |k: &str, msg: String| Err((Some(d.joint), key(k), msg));
            if p.lock.contains(&d.joint) {
                return err("joint", format!("joint {} is locked (plant.lock): a torque on it does nothing", d.joint));
            }
            if !(d.at >= 0.0 && d.at.is_finite()) {
                return err("at", format!("must be a time >= 0 s, got {}", d.at));
            }
            let kind = d.kind;
            match kind {
                DisturbanceKind::Noise if !(d.magnitude >= 0.0 && d.magnitude.is_finite()) => {
                    return err("magnitude", format!("noise: an RMS, finite and >= 0, got {}", d.magnitude))
                }
                _ if !d.magnitude.is_finite() => {
                    return err("magnitude", format!("must be finite (N m, N), got {}", d.magnitude))
                }
                _ => {}
            }
            match (kind, d.duration) {
                (DisturbanceKind::Step, Some(_)) => {
                    return err("duration", "a step lasts to the end of the run: use kind = \"pulse\"".into())
                }
                (DisturbanceKind::Pulse, None) => {
                    return err("duration", "missing: a pulse needs its length, s".into())
                }
                (_, Some(t)) if !(t > 0.0 && t.is_finite()) => {
                    return err("duration", format!("must be positive and finite, s, got {t}"))
                }
                _ => {}
            }
            match (kind, d.bandwidth) {
                (DisturbanceKind::Noise, None) => {
                    return err("bandwidth", "missing: noise needs its low-pass corner, Hz".into())
                }
                (DisturbanceKind::Noise, Some(f)) if !(f > 0.0 && f < nyquist) => {
                    return err("bandwidth", format!("must be in (0, {nyquist}) Hz (half the control rate), got {f}"))
                }
                (DisturbanceKind::Step | DisturbanceKind::Pulse, Some(_)) => {
                    return err("bandwidth", "only noise has a bandwidth".into())
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// `plant.lock`: distinct joints that exist, at least one left free,
    /// only on the simulated plant.
    fn validate_lock(&self, n: usize) -> Result<(), (String, String)> {
        let lock = &self.plant.lock;
        if lock.is_empty() {
            return Ok(());
        }
        let key = "plant.lock".to_string();
        if self.plant.backend != super::Backend::Sim {
            return Err((key, "acts on the simulated plant only (backend = \"sim\")".into()));
        }
        if let Some(j) = lock.iter().find(|&&j| !(1..=n).contains(&j)) {
            return Err((key, format!("joints are 1..={n}, got {j}")));
        }
        if let Some((i, j)) = lock.iter().enumerate().find(|(i, j)| lock[..*i].contains(j)) {
            return Err((key, format!("joint {j} is listed twice (entry {})", i + 1)));
        }
        if lock.len() == n {
            return Err((key, format!("locks every joint ({n}): leave at least one free")));
        }
        Ok(())
    }

    fn validate_plant(&self, n: usize) -> Result<(), (String, String)> {
        self.validate_realism()?;
        self.validate_external()?;
        let p = &self.plant;
        let Some(serial) = &p.serial else {
            if p.backend == super::Backend::Anat {
                return Err((
                    "plant.serial".into(),
                    "backend \"anat\" needs a [plant.serial] section with its port".into(),
                ));
            }
            if p.virtual_device.is_some() {
                return Err((
                    "plant.virtual".into(),
                    "a virtual device needs backend = \"anat\" and serial.port = \"virtual\"".into(),
                ));
            }
            return Ok(());
        };
        if p.backend != super::Backend::Anat {
            return Err(("plant.serial".into(), "a serial link needs backend = \"anat\"".into()));
        }
        if serial.port.is_empty() {
            return Err((
                "plant.serial.port".into(),
                "name the serial device (e.g. \"/dev/ttyUSB0\") or \"virtual\"".into(),
            ));
        }
        if p.virtual_device.is_some() && serial.port != super::VIRTUAL_PORT {
            return Err((
                "plant.virtual".into(),
                format!("the virtual device is only started with serial.port = \"virtual\", not {:?}", serial.port),
            ));
        }
        // Every card's wire settings (defaults from the robot file, then the overrides).
        for (j, w) in self.anat_wires().iter().enumerate() {
            w.validate(j + 1).map_err(|e| ("plant.serial.joint".to_string(), e.to_string()))?;
        }
        if serial.baud == 0 {
            return Err(("plant.serial.baud".into(), "must be positive".into()));
        }
        if let Some(t) = serial.reply_timeout {
            if !(t > 0.0 && t < self.run.period) {
                return Err((
                    "plant.serial.reply_timeout".into(),
                    format!("must be in (0, T = {} s), got {t}", self.run.period),
                ));
            }
            // On a paced line (a real port, or the virtual device at
            // line rate) no reply can come sooner than its bytes take.
            let unpaced = p.virtual_device.as_ref().is_some_and(|v| !v.line_rate);
            let line = nm_anat::exchange_time(n, serial.baud);
            if !unpaced && t <= line {
                return Err((
                    "plant.serial.reply_timeout".into(),
                    format!(
                        "{t} s is not longer than the frame's and the replies' time on the line ({:.2} ms for {n} \
                         cards at {} baud): no reply could ever be in time",
                        line * 1e3,
                        serial.baud
                    ),
                ));
            }
        }
        if serial.max_bad_periods == 0 {
            return Err(("plant.serial.max_bad_periods".into(), "must be at least 1".into()));
        }
        if serial.joint.len() > n {
            return Err(("plant.serial.joint".into(), format!("{} entries for {n} joints", serial.joint.len())));
        }
        if let Some(v) = &p.virtual_device {
            let f = &v.faults;
            if !(0.0..=1.0).contains(&f.rate) {
                return Err(("plant.virtual.faults.rate".into(), format!("must be in [0, 1], got {}", f.rate)));
            }
            if let Some(i) = v.inject.iter().find(|i| !(i.at >= 0.0 && i.at.is_finite())) {
                return Err(("plant.virtual.inject".into(), format!("`at` must be a time >= 0 s, got {}", i.at)));
            }
        }
        Ok(())
    }

    pub(super) fn validate_joint(&self, j: usize) -> Result<(), (String, String)> {
        let limit = self.robot().link[j].effort_limit;
        let u0 = self.u0(j);
        if !(u0 > 0.0 && u0 <= limit) {
            return Err(("u0".into(), format!("must be in (0, {limit}] (the actuator limit), got {u0}")));
        }
        let js = &self.joint[j];
        if matches!(js.fallback, Fallback::Brake | Fallback::Gravity) {
            for (key, v) in [("brake_kp", js.brake_kp), ("brake_kd", js.brake_kd)] {
                match v {
                    None => {
                        return Err((
                            key.into(),
                            format!("missing: the {:?} fallback needs brake_kp and brake_kd", js.fallback)
                                .to_lowercase(),
                        ))
                    }
                    Some(v) if !(v >= 0.0 && v.is_finite()) => {
                        return Err((key.into(), format!("must be >= 0 and finite, got {v}")))
                    }
                    _ => {}
                }
            }
        }
        let missing = |e: MissingGains| {
            (e.key().to_string(), format!("missing: a {0} joint needs its [joint.{0}] section", e.key()))
        };
        let scheme = self.joint[j].scheme.name();
        let checked = match self.joint[j].scheme {
            Scheme::Dnbc => self.dnbc_config(j).map_err(missing)?.validate(),
            Scheme::Dnbs => self.dnbs_config(j).map_err(missing)?.validate(),
            Scheme::Pid => {
                let cfg = self.pid_config(j).map_err(|e| match e {
                    PidError::Missing(m) => missing(m),
                    PidError::Gains { key, message, .. } => (format!("pid.{key}"), message),
                })?;
                return cfg.validate().map_err(|e| (format!("pid.{}", pid_key(&e)), e.to_string()));
            }
        };
        checked.map_err(|e| (format!("{scheme}.{}", error_key(&e)), error_message(&e)))
    }
}

fn error_message(e: &nm_control::dnbc::DnbcConfigError) -> String {
    match e {
        nm_control::dnbc::DnbcConfigError::Ekf(_, inner) => inner.to_string(),
        other => other.to_string(),
    }
}

fn error_key(e: &nm_control::dnbc::DnbcConfigError) -> String {
    use nm_control::dnbc::DnbcConfigError as E;
    match e {
        E::GainOutOfRange(k) | E::NotPositive(k) => (*k).to_string(),
        E::Ekf(b, _) => (*b).to_string(),
        E::Gain(_) => "gain".to_string(),
        E::Delay(_) => "delay_ticks".to_string(),
    }
}

fn pid_key(e: &nm_control::pid::PidConfigError) -> &'static str {
    use nm_control::pid::PidConfigError as E;
    match e {
        E::NotPositive(k) | E::Negative(k) => k,
    }
}

/// `tcp/HOST:PORT` with a port number.
fn valid_tcp_endpoint(e: &str) -> bool {
    e.strip_prefix("tcp/")
        .and_then(|a| a.rsplit_once(':'))
        .is_some_and(|(h, p)| !h.is_empty() && p.parse::<u16>().is_ok())
}
