// The page of GET /: src/serve/page/live_view.html with live_view.js inlined,
// turned into a C++ string at build time (src/serve/embed_page.cmake).
#pragma once

#include <cstddef>

namespace mocap {

extern const char kLiveViewPageHtml[];
extern const size_t kLiveViewPageHtmlBytes;  // without the terminating NUL

}  // namespace mocap
