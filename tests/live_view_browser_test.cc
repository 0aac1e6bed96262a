// The live view in a real browser: headless Chromium (Debian's chromium)
// opens the page of mocap_estimator --serve while it replays the bundled
// truck capture, and the test reads the page's DOM counters over the DevTools
// protocol until at least 20 ticks have arrived, checks them and the drawing,
// and saves a screenshot (docs/live_view.png is one). Skips, saying why, where
// chromium is not installed (scripts/setup.sh installs it, so CI runs it).
//
// The screenshot goes to live_view.png in the working folder, or to the path
// in MOCAP_LIVE_VIEW_SCREENSHOT.
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <regex>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "devtools_client.h"

namespace mocap {
namespace {

using testing_util::EndProcessGroup;
using testing_util::HeadlessChromium;
using testing_util::ReadFile;
using testing_util::Spawn;
using testing_util::WaitFor;

const std::string kData = std::string(MOCAP_SOURCE_DIR) + "/data";
const std::string kTools = MOCAP_TOOLS_DIR;
constexpr int kMinTicks = 20;

// The page's counters and what it drew, as one JSON object.
const char* const kReadPage = R"js(
(() => {
  const text = (id) => document.getElementById(id).textContent;
  const canvas = document.getElementById('view');
  const pixels = canvas.getContext('2d').getImageData(0, 0, canvas.width, canvas.height).data;
  let measured = 0;
  for (let i = 0; i < pixels.length; i += 4) {
    if (pixels[i] === 27 && pixels[i + 1] === 158 && pixels[i + 2] === 62) measured += 1;
  }
  const panels = [...document.querySelectorAll('.body-panel')].map((panel) => ({
    body: panel.dataset.body,
    status: panel.querySelector('.status').textContent,
    markers: panel.querySelector('.markers').textContent,
    solve: panel.querySelector('.solve').textContent,
  }));
  return JSON.stringify({
    ticks: Number(text('tick-count')), estimates: Number(text('estimate-count')),
    received: Number(text('frames-received')), late: Number(text('frames-late')),
    duplicate: Number(text('frames-duplicate')), malformed: Number(text('frames-malformed')),
    dropped: Number(text('messages-dropped')), state: text('run-state'),
    measured_pixels: measured, panels });
})()
)js";

class LiveViewBrowserTest : public ::testing::Test {
 protected:
  void TearDown() override { EndProcessGroup(estimator_, 10.0); }
  pid_t estimator_ = -1;
};

TEST_F(LiveViewBrowserTest, ThePageShowsTheReplayTickByTick) {
  const char* chromium_env = std::getenv("MOCAP_CHROMIUM");
  const std::string chromium = chromium_env != nullptr ? chromium_env
                                                       : testing_util::FindOnPath({"chromium", "chromium-browser"});
  if (chromium.empty()) {
    GTEST_SKIP() << "chromium is not installed (apt-get install chromium, as scripts/setup.sh does; or set "
                    "MOCAP_CHROMIUM): the live view's browser test is skipped";
  }
  const std::string dir = ::testing::TempDir() + "/live_view_browser_" + std::to_string(::getpid());
  ASSERT_EQ(std::system(("rm -rf " + dir + " && mkdir -p " + dir).c_str()), 0);

  // The browser first: it takes seconds to start on a busy machine.
  HeadlessChromium browser;
  std::string error;
  ASSERT_TRUE(browser.Launch(chromium, dir + "/profile", 1280, 860, 40.0, &error)) << error;

  // The replay: 60 s of capture at 2x, window smoother, 10 Hz ticks, the live
  // view on a free port that the estimator prints. The solve budget is wide:
  // this test is about the page, and a sanitizer build solves ten times slower
  // (over the default budget a tick outputs its prediction and the markers the
  // gate then rejects are drawn as predicted, not measured).
  const std::string estimator_log = dir + "/estimator.log";
  estimator_ = Spawn({kTools + "/mocap_estimator", "--input=" + kData + "/truck_markers.csv",
                      "--model=unicycle", "--serve=127.0.0.1:0", "--speed=2", "--max_solve_ms=1000"},
                     estimator_log);
  ASSERT_GT(estimator_, 0);
  std::string url;
  ASSERT_TRUE(WaitFor([&] {
    std::smatch match;
    const std::string log = ReadFile(estimator_log);
    if (!std::regex_search(log, match, std::regex("live view on (http://127\\.0\\.0\\.1:[0-9]+/)"))) return false;
    url = match[1];
    return true;
  }, 30.0)) << ReadFile(estimator_log);

  nlohmann::json result;
  ASSERT_TRUE(browser.Call("Page.navigate", {{"url", url}}, &result, &error)) << error;
  nlohmann::json page;
  auto read_page = [&] {
    nlohmann::json value;
    std::string read_error;
    if (!browser.Evaluate(kReadPage, &value, &read_error) || !value.is_string()) return false;
    page = nlohmann::json::parse(value.get<std::string>());
    return true;
  };
  // At least 20 ticks in the page's own counter.
  ASSERT_TRUE(WaitFor([&] { return read_page() && page["ticks"].get<int>() >= kMinTicks; }, 30.0))
      << page.dump() << "\n" << ReadFile(estimator_log);
  // The measured markers are drawn in their colour: within 15 s, a moment at
  // which the panel says markers are seen and the canvas holds pixels of the
  // measured colour (one evaluation reads both, so they describe one frame).
  EXPECT_TRUE(WaitFor([&] {
    return read_page() && page["panels"].size() == 1 &&
           page["panels"][0]["markers"].get<std::string>().rfind("0 seen", 0) != 0 &&
           page["measured_pixels"].get<int>() > 0;
  }, 15.0)) << page.dump() << "\n" << ReadFile(estimator_log);
  // For the picture: a moment with a marker predicted (the capture hides
  // truck:M1 from 10 s on), if it comes within 15 s.
  WaitFor([&] {
    return read_page() && page["panels"].size() == 1 &&
           page["panels"][0]["markers"].get<std::string>().find(" 0 predicted") == std::string::npos;
  }, 15.0);
  nlohmann::json screenshot;
  ASSERT_TRUE(browser.Call("Page.captureScreenshot", {{"format", "png"}}, &screenshot, &error)) << error;
  ASSERT_TRUE(read_page());

  EXPECT_GE(page["ticks"].get<int>(), kMinTicks) << page.dump();
  EXPECT_EQ(page["estimates"], page["ticks"]) << "one body: one estimate per tick";
  EXPECT_EQ(page["state"], "live");
  EXPECT_GT(page["received"].get<int>(), 0) << "no statistics reached the page";
  // A file has no transport: nothing late, duplicated or malformed.
  EXPECT_EQ(page["late"], 0);
  EXPECT_EQ(page["duplicate"], 0);
  EXPECT_EQ(page["malformed"], 0);
  EXPECT_EQ(page["dropped"], 0);
  ASSERT_EQ(page["panels"].size(), 1u) << page.dump();
  EXPECT_EQ(page["panels"][0]["body"], "truck");
  // A status of the wire format (a busy machine may push the window over its
  // budget: overrun).
  const std::string status = page["panels"][0]["status"];
  EXPECT_TRUE(status == "tracking" || status == "predicted" || status == "overrun" || status == "lost")
      << status;
  EXPECT_NE(page["panels"][0]["solve"].get<std::string>().find("p99"), std::string::npos);

  const std::string png = testing_util::DecodeBase64(screenshot.value("data", ""));
  ASSERT_GT(png.size(), 1000u);
  EXPECT_EQ(png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  const char* path_env = std::getenv("MOCAP_LIVE_VIEW_SCREENSHOT");
  const std::string path = path_env != nullptr ? path_env : "live_view.png";
  std::ofstream(path, std::ios::binary) << png;
  std::printf("screenshot of the live view (%d ticks): %s\n", page["ticks"].get<int>(), path.c_str());
}

}  // namespace
}  // namespace mocap
