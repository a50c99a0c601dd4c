#pragma once
// What the fleet and netns tests share: a mount's daemons started under labels DAEMON@ID, queries
// of a telemetry record per mount, a scenario copy per law, lmt-sim's batch run of it.
#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <vector>

#include "harness.hpp"
#include "sim/simulation.hpp"
#include "stack_support.hpp"
#include "telemetry/database.hpp"

namespace lmt::testing {

/// The log label of a mount's daemon: lmt-plant@lmt2 (as deploy/stack.sh names its instances).
inline std::string label(const std::string& daemon, const std::string& mount) { return daemon + "@" + mount; }

/// One integer of a query on a record, or -1 while the file or table does not exist yet.
inline std::int64_t query_int(const fs::path& db, const std::string& sql) {
  try {
    telemetry::Database d(db, true);
    telemetry::Statement q = d.prepare(sql);
    return q.step() ? sqlite3_column_int64(q.get(), 0) : -1;
  } catch (const std::exception&) {
    return -1;
  }
}

/// What the record holds of one mount's AxisState stream.
struct StreamRecord {
  std::int64_t rows = 0, distinct = 0, min_seq = -1, max_seq = -1, gaps = 0, missing = 0;
  /// Every seq from the first to the last recorded, once each, and no gap logged.
  bool complete() const { return rows > 0 && distinct == rows && max_seq - min_seq + 1 == rows && gaps == 0; }
};
inline StreamRecord axis_record(const fs::path& db, const std::string& mount) {
  const std::string w = " FROM AxisState WHERE mount_id = '" + mount + "'";
  StreamRecord r;
  r.rows = query_int(db, "SELECT COUNT(*)" + w);
  r.distinct = query_int(db, "SELECT COUNT(DISTINCT seq)" + w);
  r.min_seq = query_int(db, "SELECT MIN(seq)" + w);
  r.max_seq = query_int(db, "SELECT MAX(seq)" + w);
  r.gaps = query_int(db, "SELECT COUNT(*) FROM _gaps WHERE topic = 'AxisState' AND mount_id = '" + mount + "'");
  r.missing =
      query_int(db, "SELECT COALESCE(SUM(missing), 0) FROM _gaps WHERE topic = 'AxisState' AND mount_id = '" + mount + "'");
  return r;
}
inline std::string describe(const StreamRecord& r) {
  return "rows " + std::to_string(r.rows) + ", distinct seq " + std::to_string(r.distinct) + ", seq " +
         std::to_string(r.min_seq) + ".." + std::to_string(r.max_seq) + ", gaps " + std::to_string(r.gaps) +
         " (missing " + std::to_string(r.missing) + ")";
}

/// regulus-2023-03-01.json for `duration_s` under `law`, written to `file`.
inline Json lockstep_scenario(const fs::path& file, const std::string& law, double duration_s) {
  Json sc = load_json_file(default_deploy_dir() / "scenarios" / "regulus-2023-03-01.json");
  sc["controller"] = law;
  sc["duration_s"] = duration_s;
  sc["metrics"]["steady_from_s"] = duration_s / 2;  // a steady part inside a short run (lmt-report, lmt-sim)
  std::ofstream(file) << sc.dump(2);
  return sc;
}

/// lmt-sim's final state of that scenario (the batch run lockstep must reproduce).
inline sim::RunResult batch_run(const Json& sc, const std::string& law) {
  const config::Scenario s = config::Scenario::from_json(sc, "scenario");
  const auto ref = config::make_reference(s, env());
  return sim::run_closed_loop(s, env(), ref, law, {});
}

}  // namespace lmt::testing
