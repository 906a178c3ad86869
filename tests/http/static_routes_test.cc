// The live map's routes over real HTTP against the in-process server: the page's embedded files
// (byte for byte the sources, their content types, ETag and 304, no token needed), unknown files
// as JSON 404, the redirect of `/`, the site routes with and without a floor plan (roles, JSON,
// bytes), and the floor plan's checks, also as the real binary's refusals of its flags.
#include <filesystem>
#include <fstream>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "gtest/gtest.h"
#include "server/http/site.h"
#include "server/http/static_files.h"
#include "tests/http/http_fixture.h"
#include "tests/rpc/server_process.h"

namespace uwb {
namespace {

using test::HttpGet;
using test::kGatewayToken;
using test::kViewerToken;

std::string ReadFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

void WriteFile(const std::filesystem::path& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

google::protobuf::Struct ParseJson(const std::string& json) {
  google::protobuf::Struct s;
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(json, &s).ok()) << json;
  return s;
}

// The first bytes of a PNG of `width` x `height` (signature and IHDR: all the server reads).
std::string PngHeader(uint32_t width, uint32_t height) {
  std::string b("\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR", 16);
  for (uint32_t v : {width, height}) {
    for (int shift = 24; shift >= 0; shift -= 8) b += static_cast<char>((v >> shift) & 0xFF);
  }
  return b + std::string("\x08\x02\0\0\0", 5);
}

// A JPEG's markers up to its baseline frame header (SOF0) of `width` x `height`, after an APP0.
std::string JpegHeader(uint16_t width, uint16_t height) {
  std::string b("\xFF\xD8\xFF\xE0\x00\x10JFIF\0\x01\x01\0\0\x01\0\x01\0\0", 20);
  b += std::string("\xFF\xC0\x00\x11\x08", 5);
  for (uint16_t v : {height, width}) {
    b += static_cast<char>(v >> 8);
    b += static_cast<char>(v & 0xFF);
  }
  return b + std::string("\x03\x01\x22\0\x02\x11\x01\x03\x11\x01", 10);
}

TEST(StaticRoutesTest, ServesTheEmbeddedPageWithTypesAndEtags) {
  test::TempDir dir("http-static");
  auto server = test::StartServer(dir, test::WithHttp());
  ASSERT_NE(server, nullptr);
  const struct {
    const char* path;
    const char* file;
    const char* type;
  } pages[] = {
      {"/map/", "index.html", "text/html; charset=utf-8"},
      {"/map/index.html", "index.html", "text/html; charset=utf-8"},
      {"/map/map.js", "map.js", "text/javascript; charset=utf-8"},
      {"/map/map.css", "map.css", "text/css; charset=utf-8"},
  };
  for (const auto& p : pages) {
    SCOPED_TRACE(p.path);
    httplib::Result r = HttpGet(*server, p.path, "");  // no token: the page holds no data
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200);
    EXPECT_EQ(r->get_header_value("Content-Type"), p.type);
    EXPECT_EQ(r->get_header_value("Cache-Control"), "no-cache");
    EXPECT_EQ(r->get_header_value("X-Content-Type-Options"), "nosniff");
    // The binary carries the sources byte for byte.
    const std::string source = ReadFile(std::filesystem::path(UWB_STATIC_DIR) / p.file);
    ASSERT_FALSE(source.empty()) << UWB_STATIC_DIR << "/" << p.file;
    EXPECT_EQ(r->body, source);
    const std::string etag = r->get_header_value("ETag");
    EXPECT_EQ(etag.size(), 22u) << etag;  // a quoted 20-digit SHA-256 prefix
    EXPECT_EQ(etag.front(), '"');
  }
  // Only the page itself gets the content security policy that keeps it to this server.
  httplib::Result html = HttpGet(*server, "/map/", "");
  ASSERT_TRUE(html);
  EXPECT_NE(html->get_header_value("Content-Security-Policy").find("connect-src 'self'"),
            std::string::npos);
  httplib::Result js = HttpGet(*server, "/map/map.js", "");
  ASSERT_TRUE(js);
  EXPECT_FALSE(js->has_header("Content-Security-Policy"));
  EXPECT_NE(html->get_header_value("ETag"), js->get_header_value("ETag"));

  // Every embedded file is served, and no file the build did not list.
  ASSERT_EQ(http::EmbeddedStaticFiles().size(), 3u);
  for (const http::StaticFile& f : http::EmbeddedStaticFiles()) {
    EXPECT_EQ(std::string(f.bytes), ReadFile(std::filesystem::path(UWB_STATIC_DIR) / f.path));
  }
}

TEST(StaticRoutesTest, MatchingIfNoneMatchGets304) {
  test::TempDir dir("http-static-etag");
  auto server = test::StartServer(dir, test::WithHttp());
  ASSERT_NE(server, nullptr);
  httplib::Client c("127.0.0.1", server->http_port());
  httplib::Result first = c.Get("/map/map.js");
  ASSERT_TRUE(first);
  const std::string etag = first->get_header_value("ETag");
  for (const std::string& header :
       {etag, absl::StrCat("\"other\", ", etag), absl::StrCat("W/", etag), std::string("*")}) {
    SCOPED_TRACE(header);
    httplib::Result again = c.Get("/map/map.js", {{"If-None-Match", header}});
    ASSERT_TRUE(again);
    EXPECT_EQ(again->status, 304);
    EXPECT_TRUE(again->body.empty());
    EXPECT_EQ(again->get_header_value("ETag"), etag);
  }
  httplib::Result stale = c.Get("/map/map.js", {{"If-None-Match", "\"0123456789abcdef0123\""}});
  ASSERT_TRUE(stale);
  EXPECT_EQ(stale->status, 200);
  EXPECT_EQ(stale->body, first->body);
}

TEST(StaticRoutesTest, UnknownFilesAreJson404AndTheRootRedirects) {
  test::TempDir dir("http-static-404");
  auto server = test::StartServer(dir, test::WithHttp());
  ASSERT_NE(server, nullptr);
  for (const char* path : {"/map/nope.js", "/map/static/map.js", "/map/..%2Fmain.cc"}) {
    SCOPED_TRACE(path);
    httplib::Result r = HttpGet(*server, path, "");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 404);
    EXPECT_EQ(r->get_header_value("Content-Type"), "application/json");
    const google::protobuf::Struct e = ParseJson(r->body);
    EXPECT_EQ(e.fields().at("code").string_value(), "NOT_FOUND");
    EXPECT_NE(e.fields().at("message").string_value().find("it has index.html, map.css, map.js"),
              std::string::npos)
        << r->body;
  }
  httplib::Result missing = HttpGet(*server, "/map/nope.js", "");
  ASSERT_TRUE(missing);
  EXPECT_NE(missing->body.find("no file 'nope.js'"), std::string::npos) << missing->body;

  for (const char* path : {"/", "/map"}) {
    SCOPED_TRACE(path);
    httplib::Result r = HttpGet(*server, path, "");  // httplib's client does not follow
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 302);
    EXPECT_EQ(r->get_header_value("Location"), "/map/");
  }
}

TEST(StaticRoutesTest, SiteWithoutAFloorPlan) {
  test::TempDir dir("http-site-none");
  auto server = test::StartServer(dir, test::WithHttp());
  ASSERT_NE(server, nullptr);
  httplib::Result site = HttpGet(*server, "/api/v1/site", kViewerToken);
  ASSERT_TRUE(site);
  EXPECT_EQ(site->status, 200);
  EXPECT_EQ(site->body, "{\"floor_plan\":false}");
  httplib::Result plan = HttpGet(*server, "/api/v1/site/floor-plan", kViewerToken);
  ASSERT_TRUE(plan);
  EXPECT_EQ(plan->status, 404);
  const google::protobuf::Struct e = ParseJson(plan->body);
  EXPECT_EQ(e.fields().at("code").string_value(), "NOT_FOUND");
  EXPECT_NE(e.fields().at("message").string_value().find("--http-floor-plan"), std::string::npos);
  // Readers only, like every GET of the API.
  for (const char* path : {"/api/v1/site", "/api/v1/site/floor-plan"}) {
    SCOPED_TRACE(path);
    httplib::Result none = HttpGet(*server, path, "");
    ASSERT_TRUE(none);
    EXPECT_EQ(none->status, 401);
    EXPECT_EQ(none->get_header_value("WWW-Authenticate"), "Bearer");
    httplib::Result gateway = HttpGet(*server, path, kGatewayToken);
    ASSERT_TRUE(gateway);
    EXPECT_EQ(gateway->status, 403);
  }
  httplib::Result typo = HttpGet(*server, "/api/v1/site?plan=1", kViewerToken);
  ASSERT_TRUE(typo);
  EXPECT_EQ(typo->status, 400);
  EXPECT_NE(typo->body.find("'plan'"), std::string::npos) << typo->body;
}

TEST(StaticRoutesTest, SiteWithAFloorPlan) {
  test::TempDir dir("http-site-plan");
  const std::string png = PngHeader(640, 480) + std::string(100, '\x7f');
  WriteFile(dir.path() / "plan.png", png);
  absl::StatusOr<http::FloorPlan> plan =
      http::LoadFloorPlan((dir.path() / "plan.png").string(), -2.5, 18, 0.025);
  ASSERT_TRUE(plan.ok()) << plan.status();
  ServerConfig config = test::WithHttp();
  config.http.site.floor_plan = *plan;
  auto server = test::StartServer(dir, std::move(config));
  ASSERT_NE(server, nullptr);

  httplib::Result site = HttpGet(*server, "/api/v1/site", kViewerToken);
  ASSERT_TRUE(site);
  EXPECT_EQ(site->status, 200);
  const google::protobuf::Struct s = ParseJson(site->body);
  EXPECT_TRUE(s.fields().at("floor_plan").bool_value());
  EXPECT_EQ(s.fields().at("url").string_value(), "/api/v1/site/floor-plan");
  EXPECT_EQ(s.fields().at("content_type").string_value(), "image/png");
  EXPECT_EQ(s.fields().at("bytes").number_value(), png.size());
  EXPECT_EQ(s.fields().at("origin_x_m").number_value(), -2.5);
  EXPECT_EQ(s.fields().at("origin_y_m").number_value(), 18);
  EXPECT_EQ(s.fields().at("scale_m_per_px").number_value(), 0.025);
  EXPECT_EQ(s.fields().at("width_px").number_value(), 640);
  EXPECT_EQ(s.fields().at("height_px").number_value(), 480);

  httplib::Client c("127.0.0.1", server->http_port());
  const httplib::Headers viewer = {{"Authorization", absl::StrCat("Bearer ", kViewerToken)}};
  httplib::Result bytes = c.Get("/api/v1/site/floor-plan", viewer);
  ASSERT_TRUE(bytes);
  EXPECT_EQ(bytes->status, 200);
  EXPECT_EQ(bytes->body, png);
  EXPECT_EQ(bytes->get_header_value("Content-Type"), "image/png");
  EXPECT_NE(bytes->get_header_value("Content-Security-Policy").find("sandbox"), std::string::npos);
  const std::string etag = bytes->get_header_value("ETag");
  ASSERT_FALSE(etag.empty());
  httplib::Headers again = viewer;
  again.emplace("If-None-Match", etag);
  httplib::Result cached = c.Get("/api/v1/site/floor-plan", again);
  ASSERT_TRUE(cached);
  EXPECT_EQ(cached->status, 304);
  EXPECT_TRUE(cached->body.empty());
  httplib::Result none = c.Get("/api/v1/site/floor-plan");
  ASSERT_TRUE(none);
  EXPECT_EQ(none->status, 401);
}

TEST(FloorPlanTest, SizesFromTheFile) {
  http::FloorPlan p;
  ASSERT_TRUE(http::DescribeFloorPlan(PngHeader(1200, 800), &p).ok());
  EXPECT_EQ(p.content_type, "image/png");
  EXPECT_EQ(p.width_px, 1200);
  EXPECT_EQ(p.height_px, 800);
  ASSERT_TRUE(http::DescribeFloorPlan(JpegHeader(1024, 768), &p).ok());
  EXPECT_EQ(p.content_type, "image/jpeg");
  EXPECT_EQ(p.width_px, 1024);
  EXPECT_EQ(p.height_px, 768);
  const struct {
    std::string svg;
    int width, height;
  } svgs[] = {
      {"<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"440\" height='340px'>", 440, 340},
      {"\xEF\xBB\xBF<?xml version=\"1.0\"?>\n<svg viewBox=\"0 0 800.4 600\">", 800, 600},
      {"  <!-- plan -->\n<svg width=\"100%\" height=\"100%\" viewBox=\"-10 -10 50,40\">", 50, 40},
      {"<svg width=\"20cm\" height=\"10cm\">", 0, 0},  // no pixels: the browser measures it
  };
  for (const auto& s : svgs) {
    SCOPED_TRACE(s.svg);
    ASSERT_TRUE(http::DescribeFloorPlan(s.svg + "</svg>", &p).ok());
    EXPECT_EQ(p.content_type, "image/svg+xml");
    EXPECT_EQ(p.width_px, s.width);
    EXPECT_EQ(p.height_px, s.height);
  }
}

TEST(FloorPlanTest, RefusalsNameTheFlag) {
  const struct {
    std::string bytes;
    const char* why;
  } bad[] = {
      {"GIF89a....", "is not a PNG, JPEG or SVG image"},
      {"", "is not a PNG, JPEG or SVG image"},
      {PngHeader(10, 10).substr(0, 14), "the PNG file has no IHDR header"},
      {JpegHeader(10, 10).substr(0, 20), "the JPEG file has no frame header"},
      {std::string("\xFF\xD8\xFF\xDA\x00\x02", 6), "the JPEG file has no frame header"},
      {"<?xml version=\"1.0\"?><html></html>", "the SVG file has no <svg> element"},
  };
  for (const auto& b : bad) {
    SCOPED_TRACE(b.why);
    http::FloorPlan p;
    const absl::Status s = http::DescribeFloorPlan(b.bytes, &p);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_TRUE(absl::StartsWith(s.message(), "--http-floor-plan: ")) << s;
    EXPECT_NE(s.message().find(b.why), std::string::npos) << s;
  }

  test::TempDir dir("floor-plan-files");
  const std::string missing = (dir.path() / "missing.png").string();
  absl::StatusOr<http::FloorPlan> p = http::LoadFloorPlan(missing, 0, 0, 0.01);
  ASSERT_FALSE(p.ok());
  EXPECT_NE(p.status().message().find(absl::StrCat("--http-floor-plan: cannot read '", missing)),
            std::string::npos)
      << p.status();
  // One byte over the limit (a sparse file: nothing is written).
  const std::filesystem::path big = dir.path() / "big.png";
  WriteFile(big, PngHeader(10, 10));
  std::filesystem::resize_file(big, http::kMaxFloorPlanBytes + 1);
  p = http::LoadFloorPlan(big.string(), 0, 0, 0.01);
  ASSERT_FALSE(p.ok());
  EXPECT_NE(p.status().message().find("at most 16777216 (16 MiB)"), std::string::npos)
      << p.status();
  WriteFile(dir.path() / "notes.txt", "a floor plan, honestly");
  p = http::LoadFloorPlan((dir.path() / "notes.txt").string(), 0, 0, 0.01);
  ASSERT_FALSE(p.ok());
  EXPECT_NE(p.status().message().find("not a PNG, JPEG or SVG image"), std::string::npos);
  EXPECT_NE(p.status().message().find("notes.txt"), std::string::npos) << p.status();
  for (double scale : {0.0, -1.0, std::nan("")}) {
    p = http::LoadFloorPlan(big.string(), 0, 0, scale);
    ASSERT_FALSE(p.ok());
    EXPECT_TRUE(absl::StartsWith(p.status().message(), "--http-floor-plan-scale: ")) << p.status();
  }

  for (const char* origin : {"1", "a,b", "1,2,3", "nan,1", "inf,0", "", "1;2"}) {
    SCOPED_TRACE(origin);
    absl::StatusOr<std::pair<double, double>> o = http::ParseFloorPlanOrigin(origin);
    ASSERT_FALSE(o.ok());
    EXPECT_NE(o.status().message().find(absl::StrCat("--http-floor-plan-origin: '", origin, "'")),
              std::string::npos)
        << o.status();
  }
  absl::StatusOr<std::pair<double, double>> o = http::ParseFloorPlanOrigin(" -2.5 , 18 ");
  ASSERT_TRUE(o.ok()) << o.status();
  EXPECT_EQ(o->first, -2.5);
  EXPECT_EQ(o->second, 18);
}

// The binary refuses bad floor plan flags as usage errors (exit 2), naming the flag.
TEST(FloorPlanTest, ServerFlagsAreChecked) {
  test::TempDir dir("floor-plan-flags");
  WriteFile(dir.path() / "plan.png", PngHeader(100, 100));
  const std::string plan = (dir.path() / "plan.png").string();
  const std::string db = (dir.path() / "uwb.db").string();
  const struct {
    std::vector<std::string> flags;
    std::string error;
  } cases[] = {
      {{"--http-floor-plan", plan, "--http-floor-plan-scale", "0.01"},
       "--http-floor-plan is drawn by the live map: it needs --http-listen"},
      {{"--http-listen", "127.0.0.1:0", "--http-floor-plan", plan},
       "--http-floor-plan needs --http-floor-plan-scale"},
      {{"--http-listen", "127.0.0.1:0", "--http-floor-plan-origin", "1,2"},
       "--http-floor-plan-origin places a floor plan: give --http-floor-plan"},
      {{"--http-listen", "127.0.0.1:0", "--http-floor-plan", plan, "--http-floor-plan-scale", "-1"},
       "--http-floor-plan-scale: '-1' is not accepted"},
      {{"--http-listen", "127.0.0.1:0", "--http-floor-plan", plan, "--http-floor-plan-scale",
        "0.01", "--http-floor-plan-origin", "1"},
       "--http-floor-plan-origin: '1' is not accepted"},
      {{"--http-listen", "127.0.0.1:0", "--http-floor-plan", db + ".png", "--http-floor-plan-scale",
        "0.01"},
       "--http-floor-plan: cannot read"},
  };
  int k = 0;
  for (const auto& c : cases) {
    SCOPED_TRACE(c.error);
    std::vector<std::string> args = {"--insecure-no-auth", "--listen", "127.0.0.1:0", "--db", db};
    args.insert(args.end(), c.flags.begin(), c.flags.end());
    test::ServerProcess server(args, dir.path() / absl::StrCat("server", k++, ".log"));
    EXPECT_EQ(server.WaitExit(std::chrono::seconds(20)), 2);
    EXPECT_NE(server.Log().find(c.error), std::string::npos) << server.Log();
  }
  // A good plan starts (the server is stopped at once).
  test::ServerProcess good(
      {"--insecure-no-auth", "--listen", "127.0.0.1:0", "--db", db, "--http-listen", "127.0.0.1:0",
       "--http-floor-plan", plan, "--http-floor-plan-scale", "0.01"},
      dir.path() / "good.log");
  EXPECT_TRUE(good.WaitForLog("event=http.started", std::chrono::seconds(20))) << good.Log();
  EXPECT_EQ(good.Stop(SIGTERM), 0);
}

}  // namespace
}  // namespace uwb
