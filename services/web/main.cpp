// lmt-web: the web console. One DDS participant of the stack's domain (Monitor) and an HTTP
// server (cpp-httplib) on --http HOST:PORT, 127.0.0.1:8080 by default: the JSON API, the live
// stream (Server-Sent Events) and the page with its own assets (no CDN). Commands need the
// operator token of --token-file; without that flag the console is read-only.
#include <spdlog/spdlog.h>

#include <charconv>
#include <cmath>
#include <deque>
#include <mutex>
#include <filesystem>
#include <memory>
#include <string_view>
#include <thread>

#include "web/api.hpp"
#include "astro/catalogue.hpp"
#include "astro/observer.hpp"
#include "web/hub.hpp"
#include "model/params.hpp"
#include "web/monitor.hpp"
#include "service/daemon.hpp"
#include "service/notify.hpp"
#include "web/sky.hpp"
#include "util/clock.hpp"
#include "util/time.hpp"
// Last: with OpenSSL support it pulls in <resolv.h>, whose macros break Eigen headers after it.
#include <httplib.h>

namespace lmt::web {
namespace {

struct Endpoint {
  std::string host;
  int port = 0;
};

Endpoint parse_endpoint(const std::string& s) {
  const auto colon = s.rfind(':');
  if (colon == std::string::npos || colon == 0)
    throw ConfigError("--http: '" + s + "' is not HOST:PORT (e.g. 127.0.0.1:8080)");
  Endpoint e{s.substr(0, colon), 0};
  const std::string p = s.substr(colon + 1);
  const auto [end, ec] = std::from_chars(p.data(), p.data() + p.size(), e.port);
  if (p.empty() || ec != std::errc() || end != p.data() + p.size() || e.port < 1 || e.port > 65535)
    throw ConfigError("--http: port '" + p + "' is not an integer in [1, 65535]");
  return e;
}

void send_json(httplib::Response& res, int status, const OJson& j) {
  res.status = status;
  res.set_content(j.dump(), "application/json");
}
void send_error(httplib::Response& res, const ApiError& e) { send_json(res, e.status(), error_json(e)); }

struct Settings {
  int domain = 0;
  std::string default_mount;
  std::vector<WebOperator> operators;  ///< --token-file's; none: read-only
  double command_timeout_s = 5;
  double command_max_wait_s = 300;
  int max_stream_clients = 48;
};

class Console {
 public:
  Console(Settings s, Monitor& monitor, Hub& hub, astro::Catalogue catalogue, astro::Site site,
          model::MountLimits limits)
      : s_(std::move(s)),
        monitor_(monitor),
        hub_(hub),
        catalogue_(std::move(catalogue)),
        catalogue_json_(catalogue_json(catalogue_).dump()),
        site_(std::move(site)),
        limits_(limits),
        bounds_(track_bounds(limits_)),
        sky_limits_(sky_limits(limits_, site_, keyhole_radius_deg(site_.latitude_deg, bounds_))),
        sky_paths_([this](const astro::Star& star, TimeNs minute, double hours) {
          return sky_path(star, site_, minute, hours, 120.0, bounds_);
        }) {}

  void routes(httplib::Server& svr) {
    svr.Get("/api/info", [this](const auto&, auto& res) { info(res); });
    svr.Get("/api/mounts", [this](const auto&, auto& res) {
      send_json(res, 200, OJson{{"mounts", monitor_.mounts()}, {"default", s_.default_mount}});
    });
    svr.Get("/api/status", [this](const auto& req, auto& res) { status(req, res); });
    svr.Get("/api/events", [this](const auto& req, auto& res) {
      send_json(res, 200, OJson{{"mount", mount_of(req)}, {"events", monitor_.events(mount_of(req))}});
    });
    svr.Get("/api/catalogue", [this](const auto&, auto& res) { res.set_content(catalogue_json_, "application/json"); });
    svr.Get("/api/sky", [this](const auto& req, auto& res) { sky(req, res); });
    svr.Post("/api/commands", [this](const auto& req, auto& res) { command(req, res); });
    svr.Get("/api/plan", [this](const auto& req, auto& res) {
      const std::string mount = mount_of(req);
      if (!monitor_.status(mount)) throw unknown_mount(mount);
      const auto p = monitor_.plan(mount);
      send_json(res, 200, OJson{{"mount", mount}, {"plan", p ? *p : OJson(nullptr)}});
    });
    svr.Get("/api/whoami", [this](const auto& req, auto& res) { whoami(req, res); });
    svr.Get("/api/stream", [this](const auto&, auto& res) { stream(res); });
  }

 private:
  std::string mount_of(const httplib::Request& req) const {
    return req.has_param("mount") ? check_mount_id(req.get_param_value("mount")) : s_.default_mount;
  }

  void info(httplib::Response& res) const {
    send_json(res, 200,
              OJson{{"read_only", s_.operators.empty()},
                    {"domain", s_.domain},
                    {"default_mount", s_.default_mount},
                    {"mounts", monitor_.mounts()},
                    {"commands", client::operator_command_names()},
                    {"stream_clients", hub_.clients()},
                    {"stream_bytes", hub_.bytes()},
                    {"stream_dropped", hub_.dropped()},
                    {"sky_paths_computed", sky_paths_.computed()},
                    {"sky_paths_refused", sky_paths_.refused()},
                    {"limits", sky_limits_}});
  }

  void status(const httplib::Request& req, httplib::Response& res) const {
    const std::string mount = mount_of(req);
    const auto j = monitor_.status(mount);
    if (!j) throw unknown_mount(mount);
    send_json(res, 200, *j);
  }

  ApiError unknown_mount(const std::string& mount) const {
    std::string seen;
    for (const auto& m : monitor_.mounts()) seen += (seen.empty() ? "" : ", ") + m;
    return ApiError(404, "mount",
                    "mount: no ControllerStatus from '" + mount + "' on domain " + std::to_string(s_.domain) +
                        " (mounts seen: " + (seen.empty() ? "none" : seen) + ")");
  }

  void sky(const httplib::Request& req, httplib::Response& res) {
    const std::string mount = mount_of(req);
    double hours = 4;
    if (req.has_param("hours")) {
      const std::string h = req.get_param_value("hours");
      const auto [end, ec] = std::from_chars(h.data(), h.data() + h.size(), hours);
      if (h.empty() || ec != std::errc() || end != h.data() + h.size() || !(hours > 0) || !(hours <= 24))
        throw ApiError(400, "hours", "hours: '" + h + "' is not a number of hours in (0, 24]");
    }
    std::optional<astro::Star> star;
    if (req.has_param("star")) {
      const std::string name = req.get_param_value("star");
      try {
        star = catalogue_.find(name);
      } catch (const ConfigError& e) {
        throw ApiError(404, "star", std::string("star: ") + e.what());
      }
    } else {
      star = target_star(catalogue_, monitor_.mount_target(mount));
    }
    const TimeNs t = monitor_.mount_time(mount);
    const TimeNs start = t > 0 ? t : Clock::wall_now();
    OJson j{{"mount", mount}, {"limits", sky_limits_}, {"utc", format_utc_iso8601(start, 3)}};
    j["path"] = nullptr;
    if (star) {
      auto a = sky_paths_.get(*star, start, hours, Clock::monotonic_ns());
      if (!a.path) {
        const long retry = static_cast<long>(std::ceil(a.retry_after_s));
        res.set_header("Retry-After", std::to_string(retry));
        send_json(res, 429,
                  OJson{{"error", fmt::format("sky: more than {:.0f} new sky paths in a row, then one per {:.0f} s (each "
                                              "costs about a second of CPU); this one is not cached: retry in {} s",
                                              SkyPaths::kBurst, SkyPaths::kRefill_s, retry)},
                        {"field", "sky"},
                        {"retry_after_s", retry},
                        {"status", 429}});
        return;
      }
      j["path"] = std::move(*a.path);
      j["hours"] = a.hours;
    }
    send_json(res, 200, j);
  }

  /// Who a request is: 401 without a token or with one of nobody in --token-file, 403 on a
  /// read-only console or when `command` and the token's role may not command.
  const WebOperator& authorise(const httplib::Request& req, bool command) const {
    if (s_.operators.empty())
      throw ApiError(403, "token", "read-only: this lmt-web was started without --token-file; no commands");
    if (!req.has_header("Authorization"))
      throw ApiError(401, "token", "token: commands need an operator's token (Authorization: Bearer TOKEN)");
    const auto t = bearer_token(req.get_header_value("Authorization"));
    const WebOperator* who = t ? find_operator(s_.operators, *t) : nullptr;
    if (who == nullptr) throw ApiError(401, "token", "token: not a token of this console's --token-file");
    if (command && !who->may_command)
      throw ApiError(403, "token", "token: '" + who->name + "' is an observer; only an operator's token commands");
    return *who;
  }

  void whoami(const httplib::Request& req, httplib::Response& res) const {
    const WebOperator& who = authorise(req, false);
    send_json(res, 200, OJson{{"name", who.name}, {"role", who.may_command ? "operator" : "observer"}});
  }

  void command(const httplib::Request& req, httplib::Response& res) const {
    const WebOperator& who = authorise(req, true);
    const CommandRequest r = parse_command_request(req.body, s_.default_mount);
    if (!monitor_.status(r.mount)) throw unknown_mount(r.mount);
    const CommandResult c = monitor_.send(r, who.name, s_.command_timeout_s, s_.command_max_wait_s);
    OJson acks = OJson::array();
    for (const auto& a : c.acks) acks.push_back(ack_json(a));
    OJson j{{"command_id", c.command_id}, {"mount", r.mount}, {"name", r.name}, {"args", r.args}, {"acks", acks}};
    int code = 200;
    if (!c.final_state) {
      code = 504;
      j["final"] = nullptr;
      j["error"] = "no final answer from the owner of '" + r.name + "' in time (command id " + c.command_id + ")";
    } else {
      const auto& last = c.acks.back().ack;
      j["final"] = client::ack_name(*c.final_state);
      if (*c.final_state == bus::kAckRejected) code = 422;
      else if (*c.final_state == bus::kAckFailed || *c.final_state == bus::kAckSuperseded) code = 409;
      else if (*c.final_state == bus::kAckTimeout) code = 504;
      if (code != 200) {
        j["error"] = last.reason;
        j["field"] = refusal_field(r.name, last.reason);
      }
    }
    j["status"] = code;
    send_json(res, code, j);
  }

  void stream(httplib::Response& res) const {
    if (hub_.clients() >= s_.max_stream_clients)
      throw ApiError(503, "stream", "stream: already " + std::to_string(s_.max_stream_clients) + " clients");
    auto client = std::make_shared<Hub::Client>(hub_);
    auto cursor = std::make_shared<std::uint64_t>(hub_.head());
    res.set_header("Cache-Control", "no-cache");
    res.set_chunked_content_provider(
        "text/event-stream", [this, client, cursor, first = true](std::size_t, httplib::DataSink& sink) mutable {
          std::string out;
          if (first) {
            out = "retry: 1000\n\n";
            first = false;
          }
          if (!hub_.next(*cursor, out, std::chrono::milliseconds(1000))) {
            sink.done();
            return false;
          }
          if (out.empty()) out = ": keep-alive\n\n";
          return sink.write(out.data(), out.size());
        });
  }

  Settings s_;
  Monitor& monitor_;
  Hub& hub_;
  astro::Catalogue catalogue_;
  std::string catalogue_json_;
  astro::Site site_;
  model::MountLimits limits_;
  astro::TrackBounds bounds_;
  OJson sky_limits_;
  SkyPaths sky_paths_;
};

int run(const CommandLine& cli, const service::DaemonOptions& o, service::ShutdownSignal& shutdown) {
  const Endpoint at = parse_endpoint(cli.str("http", "127.0.0.1:8080"));
  std::vector<std::string> names;  // --allowed-host a,b:8443
  const std::string allowed_flag = cli.str("allowed-host", "");
  for (std::string_view rest = allowed_flag; !rest.empty();) {
    const auto comma = rest.find(',');
    names.emplace_back(rest.substr(0, comma));
    rest = comma == std::string_view::npos ? std::string_view() : rest.substr(comma + 1);
  }
  const HostCheck hosts(at.host, at.port, names);
  Settings s;
  s.domain = o.domain;
  s.default_mount = o.mount_id;
  if (auto f = cli.str("token-file")) s.operators = load_operators(*f);
  s.command_timeout_s = cli.number("command-timeout", Range{0.0, 600.0, true, false}, 5.0);
  s.max_stream_clients = static_cast<int>(cli.integer("max-clients", 1, 1000, 48));
  const std::filesystem::path static_dir = cli.str("static-dir", LMT_WEB_STATIC_DIR);
  const std::filesystem::path vendor_dir = cli.str("vendor-dir", LMT_WEB_VENDOR_DIR);
  for (const auto& [flag, dir] : {std::pair{"--static-dir", static_dir}, std::pair{"--vendor-dir", vendor_dir}})
    if (!std::filesystem::is_directory(dir)) throw ConfigError(std::string(flag) + ": '" + dir.string() + "' is not a directory");

  auto telescope = model::TelescopeConfig::load(o.config_dir / "telescope.json");
  auto site = astro::Site::load(o.config_dir / "site.json");
  Hub hub;
  Monitor monitor(o.domain, hub);
  Console console(s, monitor, hub, astro::Catalogue::load_default(), site, telescope.limits);

  httplib::Server svr;
  const int threads = s.max_stream_clients + 16;  // each stream holds a thread
  svr.new_task_queue = [threads] { return new httplib::ThreadPool(static_cast<std::size_t>(threads)); };
  svr.set_payload_max_length(64 * 1024);
  svr.set_keep_alive_timeout(2);
  svr.set_read_timeout(5);
  svr.set_write_timeout(5);
  // Every answer, errors and the stream included: no framing (frame-ancestors, X-Frame-Options).
  httplib::Headers headers;
  for (auto& h : security_headers("default-src 'self'; img-src 'self' data:; style-src 'self' 'unsafe-inline'"))
    headers.insert(std::move(h));
  svr.set_default_headers(std::move(headers));
  // Before any route or file: a Host that is not this console's (DNS rebinding) gets 421.
  svr.set_pre_routing_handler([&hosts](const httplib::Request& req, httplib::Response& res) {
    try {
      hosts.check(req.has_header("Host") ? std::optional(req.get_header_value("Host")) : std::nullopt);
    } catch (const ApiError& e) {
      send_error(res, e);
      return httplib::Server::HandlerResponse::Handled;
    }
    return httplib::Server::HandlerResponse::Unhandled;
  });
  console.routes(svr);
  svr.set_mount_point("/vendor/uplot", vendor_dir.string());
  svr.set_mount_point("/", static_dir.string());
  svr.set_exception_handler([](const httplib::Request& req, httplib::Response& res, std::exception_ptr ep) {
    try {
      std::rethrow_exception(ep);
    } catch (const ApiError& e) {
      send_error(res, e);
    } catch (const std::exception& e) {
      spdlog::error("{} {}: {}", req.method, req.path, e.what());
      send_json(res, 500, OJson{{"error", std::string("internal: ") + e.what()}, {"status", 500}});
    } catch (...) {
      send_json(res, 500, OJson{{"error", "internal error"}, {"status", 500}});
    }
  });
  svr.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;  // a handler's own JSON error
    const std::string what = res.status == 404 ? "not found: " + req.method + " " + req.path
                             : res.status == 413 ? "body: larger than 64 KiB"
                                                 : "HTTP " + std::to_string(res.status);
    send_json(res, res.status, OJson{{"error", what}, {"field", res.status == 413 ? "body" : "path"}, {"status", res.status}});
  });

  if (!svr.bind_to_port(at.host, at.port))
    throw ConfigError("--http: cannot listen on " + at.host + ":" + std::to_string(at.port));
  service::Notifier::Part notify("lmt-web");  // systemd: READY=1, WATCHDOG=1 from the DDS thread's loop
  std::thread dds_thread([&] { monitor.run(&notify); });
  shutdown.on_signal([&] {
    hub.stop();
    monitor.stop();
    svr.stop();
  });
  spdlog::info("lmt-web ready: http://{}:{}/ on domain {}, mount {} ({}; Host: {})", at.host, at.port, o.domain,
               o.mount_id, !s.operators.empty() ? fmt::format("{} people in --token-file", s.operators.size()) : "read-only", hosts.allowed());
  notify.ready();
  if (!shutdown.stop_requested()) svr.listen_after_bind();
  hub.stop();
  monitor.stop();
  shutdown.on_signal({});
  dds_thread.join();
  spdlog::info("lmt-web stopped");
  return 0;
}

}  // namespace
}  // namespace lmt::web

int main(int argc, char** argv) {
  lmt::service::ShutdownSignal shutdown;  // first: blocks the signals for every later thread
  return lmt::service::run_main(
      "lmt-web", "The web console: live status, plots and commands in a browser (HTTP + Server-Sent Events).",
      {{"http", "HOST:PORT", "listen here (default 127.0.0.1:8080)"},
       {"token-file", "FILE", "the console's people, a line each: NAME operator|observer TOKEN (>= 16 characters; mode 0600 or stricter); without it: read-only"},
       {"allowed-host", "NAME[,NAME...]", "Host names answered besides 127.0.0.1, localhost, [::1] (NAME or NAME:PORT)"},
       {"command-timeout", "S", "seconds to wait for a command's final ack, extended by its expected duration (default 5)"},
       {"max-clients", "N", "live-stream clients at most (default 48)"},
       {"static-dir", "DIR", "the page (default: the source tree's services/web/static)"},
       {"vendor-dir", "DIR", "uPlot's dist/ (default: the build tree's node_modules/uplot/dist)"}},
      argc, argv, [&](const lmt::CommandLine& cli, const lmt::service::DaemonOptions& o) {
        return lmt::web::run(cli, o, shutdown);
      });
}
