// Picks a square zone that one simulated tag walks into while the page watches: from the
// simulator's truth (uwb-sim --truth), a 5 x 5 m square the tag is deep inside for 3 s around
// some time T and clear of before T - 4.5 s, and that no other tag crosses meanwhile (so the
// zone's counter goes up by one while the page watches).
// Prints the polygon as uwbctl zones add --polygon takes it, and T on stderr.
//   node pick_zone.mjs TRUTH.json
import { readFileSync } from 'node:fs';

const truth = JSON.parse(readFileSync(process.argv[2], 'utf8'));
const tracks = truth.trajectories.map((t) => t.points.map((p) => ({
  t: Number(BigInt(p.time_ns) - BigInt(truth.trajectories[0].points[0].time_ns)) / 1e9,
  x: p.position.x_m || 0,
  y: p.position.y_m || 0,
})));

// Every point of `track` with t in [from, to].
const during = (track, from, to) => track.filter((p) => p.t >= from && p.t <= to);
// Chebyshev distance from the square's centre: inside a square of half-size h when <= h.
const dist = (p, c) => Math.max(Math.abs(p.x - c.x), Math.abs(p.y - c.y));

const HALF = 2.5;      // the zone's half-size, metres
const CLEAR = 0.6;     // beyond the server's hysteresis (0.3 m) and fix noise
for (let T = 6; T <= 30; T += 0.5) {
  for (const [k, track] of tracks.entries()) {
    const c = during(track, T, T)[0] || track.find((p) => p.t >= T);
    if (!c || c.x - HALF < 0.5 || c.y - HALF < 0.5) continue;
    const deep = during(track, T - 1.5, T + 1.5).every((p) => dist(p, c) <= HALF - CLEAR);
    const clearBefore = during(track, 0, T - 4.5).every((p) => dist(p, c) > HALF + CLEAR);
    const othersAway = tracks.every((o, j) => j === k ||
      during(o, T - 5, T + 2).every((p) => dist(p, c) > HALF + CLEAR));
    if (deep && clearBefore && othersAway) {
      const [x1, x2, y1, y2] = [c.x - HALF, c.x + HALF, c.y - HALF, c.y + HALF].map((v) => v.toFixed(2));
      console.log(`${x1},${y1};${x2},${y1};${x2},${y2};${x1},${y2}`);
      console.error(`pick_zone: T${k} is inside at ${T} s of the walk`);
      process.exit(0);
    }
  }
}
console.error('pick_zone: no tag of this walk enters a clear 5 x 5 m square between 6 and 30 s; change the seed');
process.exit(1);
