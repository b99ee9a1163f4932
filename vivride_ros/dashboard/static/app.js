/* vivride dashboard page.
 *
 * Data arrives as Server-Sent Events from /api/events (live) or from /api/state?t= (review).
 * Every string from the data goes into the page through textContent (never parsed as HTML), and the
 * server's Content-Security-Policy allows scripts from this server only.
 */
"use strict";

(function () {
  const LEVELS = ["NORMAL", "SPEED_LIMIT", "CLOSURE"];
  const RANGES = [["1 h", 3600], ["6 h", 21600], ["24 h", 86400], ["all", 0]];
  const TRACK_COLOURS = ["#4ea8ff", "#b388ff", "#2dd4bf", "#f472b6", "#a3e635", "#fb923c", "#93c5fd", "#fcd34d"];
  const WATCHDOG_MS = 5000;        // no event for this long: the server is not answering
  const REPEAT_ALERT_MS = 15000;   // an unacknowledged alert sounds again

  const vivride = window.vivride = {
    levelLog: [],               // {ns, level, wall_ms, received_wall_s}: what was shown, when
    alerts: { raised: 0, sounds: 0 },
    plots: {},                  // ns -> {amp, freq} uPlot instances (for tests and the bench)
    state: null,
    histories: {},              // ns -> {epoch, rows}
    renders: 0,
  };
  const panels = {};            // ns -> DOM handles and per-panel page state
  let review = false;
  let reviewT = null;
  let instance = null;
  let lastEventAt = 0;
  let connected = false;
  let es = null;

  // ---------------------------------------------------------------- small helpers
  function el(tag, cls, text) {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined && text !== null) e.textContent = String(text);
    return e;
  }
  function clear(e) { while (e.firstChild) e.removeChild(e.firstChild); }

  // ---------------------------------------------------------------- times: ISO 8601 with the zone
  // The twin of vivride_ros/timefmt.py (iso_time): the same text for the same time and zone (a
  // browser test compares them). The zone is the server's (--timezone / --local; UTC by default).
  const EPOCH_MIN_S = 1e8, FIRST_S = -62135596800, LAST_S = 253402300799;
  let zone = "UTC";
  const zoneFormats = {};
  function isEpoch(t) { return typeof t === "number" && isFinite(t) && Math.abs(t) >= EPOCH_MIN_S; }
  function pad(n, w) { let s = String(n); while (s.length < w) s = "0" + s; return s; }
  function zoneFormat(tz) {
    if (!(tz in zoneFormats)) {
      try {
        zoneFormats[tz] = new Intl.DateTimeFormat("en-US", { timeZone: tz, hourCycle: "h23", year: "numeric",
          month: "numeric", day: "numeric", hour: "numeric", minute: "numeric", second: "numeric" });
      } catch (e) { zoneFormats[tz] = null; }  // a zone this browser does not know: UTC is shown
    }
    return zoneFormats[tz];
  }
  function knownZone(tz) { return tz === "UTC" || !!zoneFormat(tz); }
  function zoneOffset(whole, tz) {
    // offset (s) of zone tz from UTC at the instant `whole` (s): its wall clock there, read as UTC
    if (tz === "UTC") return 0;
    const v = {};
    for (const part of zoneFormat(tz).formatToParts(new Date(whole * 1000))) v[part.type] = part.value;
    const u = new Date(0);
    u.setUTCFullYear(Number(v.year), Number(v.month) - 1, Number(v.day));
    u.setUTCHours(Number(v.hour), Number(v.minute), Number(v.second), 0);
    return Math.round(u.getTime() / 1000 - whole);
  }
  function offsetText(off) {
    const a = Math.abs(off);
    return (off < 0 ? "-" : "+") + pad(Math.floor(a / 3600), 2) + ":" + pad(Math.floor((a % 3600) / 60), 2) +
      (a % 60 ? ":" + pad(a % 60, 2) : "");
  }
  function isoTime(t, tz, digits) {
    if (typeof t !== "number" || !isFinite(t)) return "—";
    if (Math.abs(t) < EPOCH_MIN_S) {
      const q = Math.trunc(t * 10), a = Math.abs(q);
      return "t=" + (q < 0 ? "-" : "") + Math.floor(a / 10) + "." + (a % 10) + " s";
    }
    if (t < FIRST_S || t > LAST_S) return "(time out of range)";
    tz = tz && knownZone(tz) ? tz : "UTC";
    digits = Math.min(Math.max(Math.floor(digits || 0), 0), 3);
    const scale = Math.pow(10, digits), q = Math.floor(t * scale);
    const whole = Math.floor(q / scale), frac = q - whole * scale;
    const off = zoneOffset(whole, tz);
    const d = new Date((whole + off) * 1000);  // the zone's wall clock, read with the UTC getters
    if (d.getUTCFullYear() > 9999) return "(time out of range)";
    return pad(d.getUTCFullYear(), 4) + "-" + pad(d.getUTCMonth() + 1, 2) + "-" + pad(d.getUTCDate(), 2) + "T" +
      pad(d.getUTCHours(), 2) + ":" + pad(d.getUTCMinutes(), 2) + ":" + pad(d.getUTCSeconds(), 2) +
      (digits ? "." + pad(frac, digits) : "") + (tz === "UTC" ? "Z" : offsetText(off));
  }
  function fmtTime(t) { return isoTime(t, zone, 0); }
  vivride.isoTime = isoTime;  // (for tests: the same text as vivride_ros.timefmt.iso_time)
  function axisTimes(u, splits, axisIdx, space, incr) {
    // x-axis ticks: the time of day (HH:MM, or HH:MM:SS under a minute apart) and, at the first
    // tick and where the day changes, the date (YYYY-MM-DD) below; the axis label names the zone
    let prev = null;
    return splits.map(function (v) {
      if (!isEpoch(v)) return v === null || v === undefined ? "" : String(v);
      const iso = isoTime(v, zone, 0);
      const day = iso.slice(0, 10), time = iso.slice(11, incr < 60 ? 19 : 16);
      const label = day !== prev ? time + "\n" + day : time;
      prev = day;
      return label;
    });
  }
  function fmtDur(s) {
    if (s === null || s === undefined) return "—";
    s = Math.max(0, Math.round(s));
    const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), r = s % 60;
    if (h) return h + " h " + m + " min";
    if (m) return m + " min " + r + " s";
    return r + " s";
  }
  function num(x, digits, unit) {
    if (x === null || x === undefined) return "—";
    return x.toFixed(digits) + (unit ? " " + unit : "");
  }
  function band(adv) {
    if (!adv) return "";
    if (adv.level_name === "CLOSURE") return "Bridge closed to traffic";
    if (adv.min_speed_kmh === null || adv.max_speed_kmh === null) return "";
    const b = Math.round(adv.min_speed_kmh) + "–" + Math.round(adv.max_speed_kmh) + " km/h";
    return adv.level_name === "SPEED_LIMIT" ? "Keep " + b : "All posted speeds " + b;
  }

  // ---------------------------------------------------------------- sound (WebAudio)
  let audio = null;
  const soundBtn = document.getElementById("sound");
  soundBtn.addEventListener("click", function () {
    if (!audio) {
      try { audio = new (window.AudioContext || window.webkitAudioContext)(); } catch (e) { audio = null; }
      if (!audio) { soundBtn.textContent = "Sound: unavailable"; return; }
      audio.resume();
      soundBtn.setAttribute("aria-pressed", "true");
      soundBtn.textContent = "Sound: on";
      tone([[660, 0.12]]);
    } else if (soundBtn.getAttribute("aria-pressed") === "true") {
      soundBtn.setAttribute("aria-pressed", "false");
      soundBtn.textContent = "Sound: off";
    } else {
      soundBtn.setAttribute("aria-pressed", "true");
      soundBtn.textContent = "Sound: on";
    }
  });
  function tone(pattern) {
    if (!audio || soundBtn.getAttribute("aria-pressed") !== "true") return false;
    let t = audio.currentTime + 0.02;
    for (const [f, d] of pattern) {
      const o = audio.createOscillator(), g = audio.createGain();
      o.type = "square"; o.frequency.value = f;
      g.gain.setValueAtTime(0.0001, t);
      g.gain.exponentialRampToValueAtTime(0.25, t + 0.01);
      g.gain.exponentialRampToValueAtTime(0.0001, t + d);
      o.connect(g).connect(audio.destination);
      o.start(t); o.stop(t + d + 0.02);
      t += d + 0.08;
    }
    vivride.alerts.sounds += 1;
    return true;
  }
  function alertSound(kind, level) {
    if (kind === "link") return tone([[440, 0.5]]);
    if (level === "CLOSURE") return tone([[880, 0.18], [880, 0.18], [880, 0.18]]);
    return tone([[660, 0.2], [660, 0.2]]);
  }

  // ---------------------------------------------------------------- panels
  function makePanel(ns) {
    const root = el("article", "panel");
    root.dataset.ns = ns;
    const head = el("header", "panel-head");
    const h2 = el("h2", "bridge", ns);
    const nsEl = el("span", "ns", ns);
    const link = el("span", "link", "…");
    head.append(h2, nsEl, link);
    const lost = el("div", "lost"); lost.hidden = true;
    const alert = el("div", "alert"); alert.hidden = true;
    const alertText = el("span", "alert-text");
    const ack = el("button", "ack", "Acknowledge"); ack.type = "button";
    alert.append(alertText, ack);

    const adv = el("section", "advisory");
    const levelNote = el("div", "level-note");
    const level = el("div", "level", "—");
    const bandEl = el("div", "band");
    const badges = el("div", "badges");
    const stale = el("span", "badge stale", "STALE DATA — advisory held, not a fresh decision"); stale.hidden = true;
    const source = el("span", "badge source"); source.hidden = true;
    badges.append(stale, source);
    const reason = el("div", "reason");
    const since = el("div", "since");
    const forecast = el("div", "forecast");
    const vehicles = el("table", "vehicles");
    adv.append(levelNote, level, bandEl, badges, reason, since, forecast, vehicles);

    const trend = el("section", "trend");
    const th = el("div", "trend-head");
    th.append(el("h3", null, "Trend"));
    const rangeBtns = [];
    for (const [label, secs] of RANGES) {
      const b = el("button", null, label); b.type = "button";
      b.dataset.range = String(secs);
      b.setAttribute("aria-pressed", secs === 3600 ? "true" : "false");
      th.append(b); rangeBtns.push(b);
    }
    const ampBox = el("div", "plot amp"), freqBox = el("div", "plot freq");
    const trendNote = el("div", "trend-note");
    const modes = el("table", "modes");
    trend.append(th, ampBox, trendNote, freqBox, modes);

    const health = el("section", "health");
    const summary = el("div", "summary");
    const htable = el("table", "health-table");
    health.append(el("h3", null, "Health"), summary, htable);

    const events = el("section", "events");
    const list = el("ol");
    events.append(el("h3", null, "Event log"), list);
    const notes = el("div", "notes-panel");

    const wind = makeWind();
    root.append(head, lost, alert, adv, wind.section, trend, health, events, notes);
    document.getElementById("panels").append(root);
    const p = { ns, root, h2, link, lost, alert, alertText, level, levelNote, band: bandEl, stale, source,
      reason, since, forecast, vehicles, ampBox, freqBox, trendNote, modes, summary, htable, list, notes, rangeBtns,
      range: review ? 0 : 3600, amp: null, freq: null, plotKey: "", dirty: true, lastSeq: null,
      lastLevel: undefined, alertLevel: null, wind: wind };
    ack.addEventListener("click", function () { p.alert.hidden = true; p.root.dataset.alert = "off"; p.alertLevel = null; });
    for (const b of rangeBtns) {
      b.addEventListener("click", function () {
        p.range = Number(b.dataset.range);
        for (const o of rangeBtns) o.setAttribute("aria-pressed", o === b ? "true" : "false");
        p.dirty = true; drawPlots(p);
      });
    }
    if (review) for (const b of rangeBtns) b.setAttribute("aria-pressed", b.dataset.range === "0" ? "true" : "false");
    panels[ns] = p;
    return p;
  }

  function renderAdvisory(p, b, live) {
    const adv = b.advisory;
    p.root.dataset.level = adv ? adv.level_name : "NONE";
    p.root.dataset.stale = adv && adv.stale_data ? "true" : "false";
    p.root.dataset.live = live ? "true" : "false";
    p.levelNote.textContent = live ? (review ? "in force at the selected time" : "in force now")
      : "LAST KNOWN — not live";
    if (!adv) {
      p.level.textContent = "NO ADVISORY";
      p.band.textContent = "";
      p.reason.textContent = "The node has published no advisory yet (warming up, or waiting for data).";
      p.since.textContent = ""; p.forecast.textContent = "";
      p.stale.hidden = true; p.source.hidden = true; clear(p.vehicles);
      return;
    }
    p.level.textContent = adv.level_name.replace("_", " ");
    p.band.textContent = band(adv);
    p.stale.hidden = !adv.stale_data;
    if (adv.source === null || adv.source === undefined) {
      p.source.hidden = true;
    } else {
      p.source.hidden = false;
      let s = adv.source;
      if (adv.source === "MANUAL") {
        const who = [adv.operator, adv.source_name].filter(Boolean).join(", ");
        if (who) s += " — " + who;
        if (adv.override_expires_s) s += " (until " + fmtTime(adv.override_expires_s) + ")";
      }
      p.source.textContent = s;
      p.source.className = "badge source" + (adv.source === "MANUAL" ? " manual" : "");
    }
    p.reason.textContent = adv.reason;
    p.since.textContent = adv.since_s ? "In force since " + fmtTime(adv.since_s) + " (for " + fmtDur(b.since_age_s) + ")"
      : "In force since: not known";
    const f = [];
    if (adv.time_to_closure_s !== null && adv.time_to_closure_s !== undefined) f.push("closure limit in " + fmtDur(adv.time_to_closure_s));
    if (adv.time_to_comfort_limit_s !== null && adv.time_to_comfort_limit_s !== undefined) f.push("comfort limit in " + fmtDur(adv.time_to_comfort_limit_s));
    p.forecast.textContent = f.length ? "Forecast: " + f.join("; ") : "";
    p.forecast.className = "forecast" + (f.length ? " urgent" : "");
    clear(p.vehicles);
    if (adv.vehicle_limits.length) {
      const hr = el("tr"); hr.append(el("th", null, "vehicle"), el("th", null, "allowed speeds"));
      p.vehicles.append(hr);
      for (const v of adv.vehicle_limits) {
        const tr = el("tr");
        const lim = v.allowed && v.min_speed_kmh !== null && v.max_speed_kmh !== null
          ? Math.round(v.min_speed_kmh) + "–" + Math.round(v.max_speed_kmh) + " km/h" : "not allowed";
        tr.append(el("td", null, v.vehicle), el("td", null, lim));
        p.vehicles.append(tr);
      }
    }
  }

  // The wind and the VIV watches (issue 25): information beside the advisory, never a level.
  function makeWind() {
    const section = el("section", "wind");
    section.hidden = true;
    const deck = el("div", "wind-deck");
    const watches = el("ul", "watches");
    const note = el("div", "wind-note", "A watch is information: the advisory follows the measured motion.");
    section.append(el("h3", null, "Wind"), deck, watches, note);
    return { section: section, deck: deck, watches: watches, note: note };
  }

  function degrees(x) { return x === null || x === undefined ? "—" : Math.round(x) + "°"; }

  function renderWind(p, b) {
    const w = p.wind, st = b.state;
    const wind = st ? st.wind : null, list = st && st.watches ? st.watches : [];
    w.section.hidden = !wind && !list.length;
    clear(w.watches);
    if (w.section.hidden) return;
    w.deck.textContent = wind
      ? "Deck wind " + num(wind.speed_mps, 1, "m/s") + " from " + degrees(wind.direction_deg)
        + (wind.incidence_deg !== null ? " (incidence " + degrees(wind.incidence_deg) + ")" : "")
        + ", turbulence " + num(wind.turbulence_intensity, 2, "") + " over " + num(wind.averaging_s, 0, "s")
      : "Deck wind: no data";
    for (const x of list) {
      const li = el("li", "watch" + (x.held ? " held" : ""), x.text);
      li.dataset.mode = x.bridge_mode_name;
      li.title = "lock-in window " + num(x.speed_min_mps, 1, "") + "–" + num(x.speed_max_mps, 1, "m/s")
        + " from " + degrees(x.sector_start_deg) + "–" + degrees(x.sector_end_deg);
      w.watches.append(li);
    }
    p.root.dataset.watch = list.length ? "on" : "off";
  }

  function renderModes(p, b) {
    clear(p.modes);
    const st = b.state;
    if (!st || !st.modes.length) return;
    const hr = el("tr");
    const extra = st.modes.some(function (m) { return m.amplitude_now_m !== null || m.shape_mac !== null; });
    const heads = ["mode", "state", "f", "A", "A / closure", "comfort A", "forecast"];
    if (extra) heads.push("A now", "shape MAC");
    for (const h of heads) hr.append(el("th", null, h));
    p.modes.append(hr);
    for (const m of st.modes) {
      const tr = el("tr");
      tr.dataset.key = m.key || "";
      tr.dataset.matters = m.matters ? "true" : "false";
      if (!m.matters) tr.className = "quiet";
      const closure = m.closure_amplitude_m !== null ? m.closure_amplitude_m
        : (m.frequency_hz ? b.closure_coefficient_m_hz / m.frequency_hz : null);
      const ratio = closure && m.amplitude_m !== null ? m.amplitude_m / closure : null;
      const rc = el("td");
      if (ratio !== null) {
        const bar = el("span", "ratio" + (ratio >= 1 ? " over" : ratio >= 0.7 ? " warn" : ""));
        bar.style.width = Math.min(100, Math.round(ratio * 60)) + "px";
        rc.append(bar, document.createTextNode(Math.round(ratio * 100) + " %"));
      } else rc.textContent = "—";
      const fc = [];
      if (m.time_to_closure_s !== null) fc.push("closure " + fmtDur(m.time_to_closure_s));
      if (m.time_to_comfort_limit_s !== null) fc.push("comfort " + fmtDur(m.time_to_comfort_limit_s));
      const dom = st.dominant_track === m.track_id ? " (governing)" : "";
      tr.append(el("td", null, (m.label || "track #" + m.track_id) + dom), el("td", null, m.state_name),
        el("td", null, num(m.frequency_hz, 3, "Hz")),
        el("td", null, num(m.amplitude_m, 3, "m") + (m.amplitude_std_m !== null ? " ± " + num(m.amplitude_std_m, 3) : "")),
        rc, el("td", null, num(m.comfort_amplitude_m, 3, "m")), el("td", null, fc.length ? fc.join(", ") : "—"));
      if (extra) {  // issue 9's amplitude of now, issue 15's mode-shape check, once the messages carry them
        // the shape check means something only for a mode in VIV or near a limit (a quiet
        // peak's shape is noise: "0.51 (mismatch)" there alarmed for nothing)
        const shape = m.shape_mac === null || !m.matters ? "—"
          : m.shape_mac.toFixed(2) + (m.shape_ok === false ? " (mismatch)" : "");
        tr.append(el("td", null, num(m.amplitude_now_m, 3, "m")), el("td", null, shape));
      }
      p.modes.append(tr);
    }
  }

  function renderHealth(p, b) {
    clear(p.htable);
    const sensors = b.health.filter(function (h) { return h.kind === "sensor"; });
    const ok = sensors.filter(function (h) { return h.level === 0; }).length;
    if (!b.health.length) {
      p.summary.textContent = b.bridge ? "No /diagnostics received for bridge " + b.bridge + " yet."
        : "No /diagnostics yet (the bridge name is learnt from the node's first message).";
      return;
    }
    p.summary.textContent = ok + " of " + sensors.length + " sensors OK" +
      (b.state ? "; " + b.state.sensors_ok + " delivered fresh data at the last update" : "");
    const hr = el("tr");
    hr.append(el("th", null, ""), el("th", null, "status"), el("th", null, "message"));
    p.htable.append(hr);
    for (const h of b.health) {
      const tr = el("tr");
      tr.dataset.level = h.level_name;
      tr.dataset.id = h.id;
      tr.dataset.kind = h.kind;
      if (h.level >= 2) tr.className = "failing";
      const label = h.kind === "sensor" ? h.id : h.id.replace("_", " ");
      const lv = el("span", "lvl", h.level >= 2 ? h.level_name + " — FAILING" : h.level_name);
      const c = el("td"); c.append(lv);
      tr.append(el("td", null, label), c, el("td", "msg", h.message));
      p.htable.append(tr);
    }
  }

  function renderEvents(p, b) {
    clear(p.list);
    for (const e of b.events) {
      const li = el("li");
      li.dataset.kind = e.kind;
      let what = e.kind;
      if (e.level_name) what = e.level_name + (e.kind === "initial" ? "" : " (" + e.kind + ")");
      const b2 = e.level_name ? band(e) : "";
      li.append(el("span", "t", fmtTime(e.t)), el("span", "k", what),
        el("span", "ev-text", (b2 ? b2 + " — " : "") + e.text));
      p.list.append(li);
    }
    if (b.events_dropped) p.list.append(el("li", null, b.events_dropped + " older event(s) not kept"));
  }

  function raiseAlerts(p, b, fresh) {
    // New events since the last render: escalations and lost links are alerts (seen + heard).
    const seqs = b.events.map(function (e) { return e.seq; });
    const maxSeq = seqs.length ? Math.max.apply(null, seqs) : 0;
    if (p.lastSeq === null || fresh) { p.lastSeq = maxSeq; return; }
    const news = b.events.filter(function (e) { return e.seq > p.lastSeq; }).reverse();
    p.lastSeq = Math.max(p.lastSeq, maxSeq);
    for (const e of news) {
      const escal = e.kind === "escalation" || (e.kind === "link" && e.text.indexOf("connection lost") === 0);
      if (!escal) continue;
      vivride.alerts.raised += 1;
      p.alertLevel = e.level_name || "LINK";
      p.alertKind = e.kind;
      p.alertText.textContent = (e.kind === "link" ? "" : "ESCALATION: " + (e.from_level_name || "?") + " → " + e.level_name +
        (band(e) ? " (" + band(e) + ")" : "") + " at " + fmtTime(e.t) + " — ") + e.text;
      p.alert.hidden = false;
      p.root.dataset.alert = "on";
      p.alertSoundedAt = Date.now();
      alertSound(e.kind, e.level_name);
    }
  }

  function renderPanel(b, fresh) {
    const p = panels[b.ns] || makePanel(b.ns);
    const live = review || (connected && b.link.status === "live");
    p.h2.textContent = b.bridge || "(bridge name not known yet)";
    p.root.dataset.link = review ? "review" : b.link.status;
    p.link.textContent = review ? "REVIEW" : (b.link.status === "live" ? "LIVE" : b.link.status === "lost" ? "CONNECTION LOST" : "NO CONNECTION");
    const lostMsg = review ? "" : (b.link.status !== "live" ? (b.link.status === "lost" ? "CONNECTION LOST — " : "NO CONNECTION — ") + b.link.message : "");
    p.lost.hidden = !lostMsg;
    p.lost.textContent = lostMsg;
    renderAdvisory(p, b, live);
    renderWind(p, b);
    renderModes(p, b);
    renderHealth(p, b);
    renderEvents(p, b);
    clear(p.notes);
    for (const n of b.notes) p.notes.append(el("div", null, n));
    p.closureCoef = b.closure_coefficient_m_hz;
    p.closureFrom = b.closure_coefficient_from;
    p.cursorT = review ? reviewT : null;
    if (!review) raiseAlerts(p, b, fresh);
    const shown = b.advisory ? b.advisory.level_name : null;
    if (shown !== p.lastLevel) {
      p.lastLevel = shown;
      vivride.levelLog.push({ ns: b.ns, level: shown, wall_ms: Date.now(),
        received_wall_s: b.advisory ? b.advisory.received_wall_s : null });
    }
    if (review) { p.dirty = true; }
  }

  function render(state, fresh) {
    vivride.state = state;
    vivride.renders += 1;
    document.body.dataset.mode = state.mode;
    document.getElementById("mode").textContent = state.mode === "review" ? "REVIEW" : "LIVE";
    const notes = document.getElementById("notes");
    clear(notes);
    for (const n of state.notes) notes.append(el("li", null, n));
    const tz = state.time_zone || "UTC";
    if (!knownZone(tz)) notes.append(el("li", null, "This browser does not know the time zone " + tz + ": times are shown in UTC."));
    zone = knownZone(tz) ? tz : "UTC";
    if (!window.uPlot) notes.append(el("li", null, "Trend plots unavailable: the plotting library did not load."));
    const t = state.time.t !== null ? state.time.t : null;
    if (review && reviewT === null) reviewT = t;
    for (const b of state.bridges) renderPanel(b, fresh);
    document.getElementById("clock").textContent = review ? "" : "data time " + fmtTime(newestNow(state));
    if (review) renderReviewBar(state, t);
  }
  function newestNow(state) {
    let t = null;
    for (const b of state.bridges) if (b.now_s !== null && (t === null || b.now_s > t)) t = b.now_s;
    return t;
  }

  // ---------------------------------------------------------------- trend plots (uPlot)
  // One line per bridge mode (the server keys the rows' modes by bridge mode: "b<index>", or
  // "t<track>" for motion the bridge model does not have) with its own closure and comfort
  // amplitude; only the modes that matter in the shown span (VIV, or near a limit: the server's
  // "hot"), at most MAX_TREND_MODES, the closest to their limits first. With none, the one
  // closest to its limit, marked quiet.
  const MAX_TREND_MODES = 4;
  function modesInSpan(rows, x0, x1) {
    const info = {};
    for (const r of rows) {
      if (r.t < x0 || r.t > x1) continue;
      for (const key in r.modes) {
        const m = r.modes[key];
        const lim = Math.min(m.c > 0 ? m.c : Infinity, m.k > 0 ? m.k : Infinity);
        const amp = Math.max(m.a || 0, m.an || 0);
        const i = info[key] || (info[key] = { key: key, label: key, ratio: 0, hot: false });
        if (m.lb) i.label = m.lb;  // the newest label (an unmodelled track's frequency)
        if (isFinite(lim)) i.ratio = Math.max(i.ratio, amp / lim);
        i.hot = i.hot || !!m.hot;
      }
    }
    const all = Object.keys(info).map(function (k) { return info[k]; })
      .sort(function (a, b) { return b.ratio - a.ratio; });
    let shown = all.filter(function (i) { return i.hot; }).slice(0, MAX_TREND_MODES);
    const quiet = !shown.length;
    if (quiet) shown = all.slice(0, 1);
    shown.sort(function (a, b) { return a.key < b.key ? -1 : a.key > b.key ? 1 : 0; });  // steady colours
    return { modes: shown, quiet: quiet, others: all.length - shown.length };
  }

  function buildData(p, rows) {
    const span = xRange(p, rows);
    const sel = modesInSpan(rows, span[0], span[1]);
    const x = rows.map(function (r) { return r.t; });
    const amp = [x], freq = [x];
    const ts = { label: "time (" + zone + ")", value: function (u, v) { return fmtTime(v); } };
    const ampSeries = [ts], freqSeries = [ts];
    const col = function (key, f) { return rows.map(function (r) { const m = r.modes[key]; return m ? f(m) : null; }); };
    sel.modes.forEach(function (mi, i) {
      const c = TRACK_COLOURS[i % TRACK_COLOURS.length];
      const name = mi.label + (sel.quiet ? " (quiet)" : "");
      amp.push(col(mi.key, function (m) { return m.a; }));
      ampSeries.push({ label: name + " A (m)", stroke: c, width: 2 });
      amp.push(col(mi.key, function (m) { return m.c; }));
      ampSeries.push({ label: mi.label + " closure amplitude (m)", stroke: c, width: 1.5, dash: [8, 5] });
      const k = col(mi.key, function (m) { return m.k; });
      if (k.some(function (v) { return v !== null && v !== undefined; })) {
        amp.push(k);
        ampSeries.push({ label: mi.label + " comfort amplitude (m)", stroke: c, width: 1, dash: [2, 4] });
      }
      freq.push(col(mi.key, function (m) { return m.f; }));
      freqSeries.push({ label: name + " f (Hz)", stroke: c, width: 2 });
    });
    p.trendNote.textContent = sel.others ? sel.others + " other mode(s) in this span " +
      (sel.quiet ? "also quiet" : "quiet or far from the limits") + ": not drawn (the table lists the tracked modes)" : "";
    return { amp, freq, ampSeries, freqSeries, modes: sel.modes,
      key: zone + "|" + ampSeries.map(function (s) { return s.label; }).join("|") };
  }

  function levelStrip(p) {
    // A strip along the bottom of the amplitude plot coloured by the advisory in force.
    return function (u) {
      const rows = (vivride.histories[p.ns] || { rows: [] }).rows;
      if (!rows.length) return;
      const ctx = u.ctx, top = u.bbox.top + u.bbox.height - 8 * devicePixelRatio, h = 8 * devicePixelRatio;
      const colours = { "-1": "#5b6673", "0": "#1f9d55", "1": "#e0a100", "2": "#d92d20" };
      ctx.save();
      for (let i = 0; i < rows.length; i++) {
        const x0 = u.valToPos(rows[i].t, "x", true);
        const x1 = i + 1 < rows.length ? u.valToPos(rows[i + 1].t, "x", true) : x0 + 2;
        if (x1 < u.bbox.left || x0 > u.bbox.left + u.bbox.width) continue;
        ctx.fillStyle = colours[String(rows[i].lv)] || "#5b6673";
        ctx.fillRect(Math.max(x0, u.bbox.left), top, Math.max(1, Math.min(x1, u.bbox.left + u.bbox.width) - Math.max(x0, u.bbox.left)), h);
      }
      if (p.cursorT !== null && p.cursorT !== undefined) {
        const cx = u.valToPos(p.cursorT, "x", true);
        ctx.strokeStyle = "#ffffff"; ctx.lineWidth = 2 * devicePixelRatio;
        ctx.beginPath(); ctx.moveTo(cx, u.bbox.top); ctx.lineTo(cx, u.bbox.top + u.bbox.height); ctx.stroke();
      }
      ctx.restore();
    };
  }

  function xRange(p, rows) {
    if (!rows.length) return [0, 1];
    const last = rows[rows.length - 1].t, first = rows[0].t;
    if (!p.range) return [first, Math.max(last, first + 1)];
    return [Math.max(first, last - p.range), Math.max(last, first + 1)];  // no empty hour of axis
  }

  function drawPlots(p) {
    if (!window.uPlot) return;
    const hist = vivride.histories[p.ns];
    const rows = hist ? hist.rows : [];
    if (!rows.length) {
      if (!p.amp) { clear(p.ampBox); p.ampBox.append(el("div", "plot-empty", "No trend data yet.")); }
      return;
    }
    const d = buildData(p, rows);
    const width = Math.max(300, p.ampBox.clientWidth || p.root.clientWidth * 0.6);
    const timeAxis = isEpoch(rows[0].t);
    if (!p.amp || p.plotKey !== d.key || p.timeAxis !== timeAxis) {
      if (p.amp) p.amp.destroy();
      if (p.freq) p.freq.destroy();
      clear(p.ampBox); clear(p.freqBox);
      const axes = function (unit) {
        const xAxis = { stroke: "#8b98a5", grid: { stroke: "#2c3642" }, label: timeAxis ? "time (" + zone + ")" : "t (s)" };
        if (timeAxis) { xAxis.values = axisTimes; xAxis.size = 52; }
        return [xAxis, { stroke: "#8b98a5", grid: { stroke: "#2c3642" }, label: unit, size: 60 }];
      };
      // nice tick times in the shown zone, not in the browser's
      const tzDate = function (ts) { return uPlot.tzDate(new Date(ts * 1e3), zone === "UTC" ? "Etc/UTC" : zone); };
      p.amp = new uPlot({ width: width, height: 240, title: "Amplitude at the antinode vs each mode's limits",
        tzDate: tzDate,
        scales: { x: { time: timeAxis, range: function () { return xRange(p, (vivride.histories[p.ns] || { rows: [] }).rows); } },
          y: { range: function (u, lo, hi) { return [0, Math.max(hi || 0, 0.01) * 1.1]; } } },
        series: d.ampSeries, axes: axes("m"), hooks: { draw: [levelStrip(p)] } }, d.amp, p.ampBox);
      p.freq = new uPlot({ width: width, height: 170, title: "Frequency track", tzDate: tzDate,
        scales: { x: { time: timeAxis, range: function () { return xRange(p, (vivride.histories[p.ns] || { rows: [] }).rows); } } },
        series: d.freqSeries, axes: axes("Hz") }, d.freq, p.freqBox);
      p.plotKey = d.key; p.timeAxis = timeAxis;
    } else {
      p.amp.setData(d.amp);
      p.freq.setData(d.freq);
    }
    vivride.plots[p.ns] = { amp: p.amp, freq: p.freq, modes: d.modes };
    p.dirty = false;
  }

  setInterval(function () {
    for (const ns in panels) if (panels[ns].dirty) drawPlots(panels[ns]);
    // An unacknowledged alert sounds again.
    for (const ns in panels) {
      const p = panels[ns];
      if (p.alertLevel && Date.now() - (p.alertSoundedAt || 0) > REPEAT_ALERT_MS) {
        p.alertSoundedAt = Date.now();
        alertSound(p.alertKind, p.alertLevel);
      }
    }
  }, 300);
  window.addEventListener("resize", function () {
    for (const ns in panels) {
      const p = panels[ns];
      if (p.amp) { const w = Math.max(300, p.ampBox.clientWidth); p.amp.setSize({ width: w, height: 240 }); p.freq.setSize({ width: w, height: 170 }); }
    }
  });

  function setHistory(h) {
    vivride.histories[h.ns] = { epoch: h.epoch, seq: h.seq, rows: h.rows, max_rows: h.max_rows };
    if (panels[h.ns]) panels[h.ns].dirty = true;
  }
  function addRows(msg) {
    const h = vivride.histories[msg.ns];
    if (!h || h.epoch !== msg.epoch) { refetchHistory(msg.ns); return; }
    for (const r of msg.rows) { h.rows.push(r); h.seq = r.seq; }
    // The server decimates; the page refetches its bounded history rather than grow for ever.
    if (h.rows.length > 1.5 * h.max_rows + 100) refetchHistory(msg.ns);
    if (panels[msg.ns]) panels[msg.ns].dirty = true;
  }
  function refetchHistory(ns) {
    fetch("/api/history?ns=" + encodeURIComponent(ns)).then(function (r) { return r.json(); }).then(setHistory)
      .catch(function () { /* the event stream reports the connection */ });
  }

  // ---------------------------------------------------------------- review mode
  const slider = document.getElementById("slider");
  let reviewTimer = null;
  function renderReviewBar(state, t) {
    const bar = document.getElementById("review");
    bar.hidden = false;
    if (state.time.first_s === null) return;
    slider.min = String(Math.floor(state.time.first_s));
    slider.max = String(Math.ceil(state.time.last_s));
    if (!slider.dataset.init) { slider.dataset.init = "1"; slider.value = String(reviewT); }
    document.getElementById("review-time").textContent = fmtTime(reviewT);
  }
  function loadAt(t) {
    reviewT = t;
    document.getElementById("review-time").textContent = fmtTime(t);
    fetch("/api/state?t=" + encodeURIComponent(String(t))).then(function (r) { return r.json(); })
      .then(function (s) { render(s, true); document.body.dataset.reviewT = String(t); });
  }
  slider.addEventListener("input", function () {
    clearTimeout(reviewTimer);
    const t = Number(slider.value);
    reviewTimer = setTimeout(function () { loadAt(t); }, 60);
  });
  function jumpChange(dir) {
    const times = [];
    for (const ns in vivride.histories) {
      const rows = vivride.histories[ns].rows;
      for (let i = 1; i < rows.length; i++) if (rows[i].lv !== rows[i - 1].lv) times.push(rows[i].t);
    }
    times.sort(function (a, b) { return a - b; });
    const cur = reviewT || 0;
    const next = dir > 0 ? times.find(function (x) { return x > cur + 0.5; })
      : times.slice().reverse().find(function (x) { return x < cur - 0.5; });
    if (next !== undefined) { slider.value = String(next); loadAt(next); }
  }
  document.getElementById("review-prev").addEventListener("click", function () { jumpChange(-1); });
  document.getElementById("review-next").addEventListener("click", function () { jumpChange(1); });

  // ---------------------------------------------------------------- connection (SSE, else polling)
  // The event stream is the live path. When the server refuses it (every stream taken: it
  // answers 503, the EventSource closes), the page polls /api/state every POLL_MS, says so in the
  // header, and tries the stream again every STREAM_RETRY_MS.
  const POLL_MS = 1000, STREAM_RETRY_MS = 15000;
  let pollTimer = null, lastStreamTry = 0;
  function setConn(status, text) {
    connected = status === "open" || status === "polling";
    document.body.dataset.conn = status;
    document.getElementById("conn").textContent = text;
    const banner = document.getElementById("banner");
    if (status === "lost" && !review) {
      banner.hidden = false;
      banner.textContent = "CONNECTION LOST — the dashboard server does not answer; reconnecting by itself…";
      if (vivride.state) for (const b of vivride.state.bridges) renderPanel(b, false);
    } else if (status === "lost") {
      banner.hidden = false;
      banner.textContent = "CONNECTION LOST — the dashboard server does not answer.";
    } else {
      banner.hidden = true;
    }
  }
  function lost() {
    if (document.body.dataset.conn !== "lost") {
      setConn("lost", "CONNECTION LOST");
      if (!review) {
        vivride.alerts.raised += 1;
        alertSound("link", null);
      }
    }
  }
  function getState() {
    return fetch("/api/state", { cache: "no-store" }).then(function (r) {
      if (!r.ok) throw new Error("HTTP " + r.status);
      return r.json();
    });
  }
  function pollingText(s) {
    const v = s.server;
    const why = v ? "the server's " + v.max_streams + " event streams are taken (" + v.streams + " in use, at most " +
      v.max_streams_per_address + " per address)" : "the event stream was refused";
    return "live by polling /api/state every " + (POLL_MS / 1000) + " s: " + why;
  }
  function startPolling(s) {
    if (es) { es.close(); es = null; }
    if (!pollTimer) pollTimer = setInterval(poll, POLL_MS);
    vivride.polling = true;
    applyPolled(s);
  }
  function stopPolling() {
    if (pollTimer) { clearInterval(pollTimer); pollTimer = null; }
    vivride.polling = false;
  }
  function applyPolled(s) {
    lastEventAt = Date.now();
    review = s.mode === "review";
    const fresh = instance !== s.instance;
    instance = s.instance;
    setConn("polling", pollingText(s));
    if (!review || fresh || !vivride.state) render(s, fresh);  // review: the slider decides what is shown
    for (const b of s.bridges) {
      const h = vivride.histories[b.ns];
      if (!h || h.epoch !== b.history.epoch || h.seq !== b.history.seq) refetchHistory(b.ns);
    }
  }
  function poll() {
    getState().then(function (s) {
      const wasLost = document.body.dataset.conn === "lost";
      applyPolled(s);
      if (wasLost || Date.now() - lastStreamTry > STREAM_RETRY_MS) connect();  // a stream free again?
    }).catch(lost);
  }
  function connect() {
    if (es) es.close();
    lastStreamTry = Date.now();
    const me = es = new EventSource("/api/events");
    es.addEventListener("snapshot", function (ev) {
      lastEventAt = Date.now();
      stopPolling();
      const msg = JSON.parse(ev.data);
      review = msg.state.mode === "review";
      const fresh = instance !== msg.state.instance;   // a restarted server numbers events anew
      instance = msg.state.instance;
      setConn("open", review ? "connected (review)" : "connected");
      for (const h of msg.history) setHistory(h);
      render(msg.state, fresh);
      for (const ns in panels) drawPlots(panels[ns]);
    });
    es.addEventListener("state", function (ev) {
      lastEventAt = Date.now();
      if (!connected) setConn("open", "connected");
      if (review) return;  // review: the slider decides what is shown; this is a heartbeat
      render(JSON.parse(ev.data), false);
    });
    es.addEventListener("rows", function (ev) { lastEventAt = Date.now(); addRows(JSON.parse(ev.data)); });
    es.addEventListener("history", function (ev) { lastEventAt = Date.now(); setHistory(JSON.parse(ev.data)); });
    es.onerror = function () {
      if (me !== es) return;
      const closed = me.readyState === 2;  // the server answered without a stream (refused), or gave up
      if (closed) { me.close(); es = null; }
      if (pollTimer) return;               // polling already: the stream was only being retried
      // Is the server there? Yes: a refused stream means polling; a broken one reconnects by
      // itself. No: the connection is lost.
      getState().then(function (s) {
        if (closed) startPolling(s);
      }).catch(function () {
        lost();
        if (closed) setTimeout(connect, 2000);  // closed for good: start again
      });
    };
  }
  setInterval(function () {
    if (connected && !pollTimer && Date.now() - lastEventAt > WATCHDOG_MS) { lost(); connect(); }
  }, 1000);
  connect();
})();
