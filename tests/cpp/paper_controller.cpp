// The paper's controller from C++ alone: the robot from its MJCF (<hqp/robot.hpp>), the
// stack and gains from a parameter file, the compiled tick (<hqp/tick.hpp>) run over the
// states of a second file, the commanded torques tau_c written to a third. No Python: this
// program is what "the core can be used without Python" means, and tests/test_cpp_core.py
// builds it, writes the parameter file from the Python controller of configs/paper.yaml and
// holds the torques to those of the Python tick.
//
//   paper_controller PARAMETERS STATES OUTPUT
//
// PARAMETERS: one "key value..." a line ('#' starts a comment); the robot and the controller's
// flags first, then one block per level, highest priority first, each opened by
// "task TYPE NAME" (TYPE: cartesian_impedance, rcm or joint_compliance):
//
//   mjcf PATH                     base_position X Y Z        base_rpy_deg R P Y
//   tool_length L                 armature A1 ... An         model_error MASS INERTIA
//   trocar X Y Z                  torque_scale S             [torque_per_joint T1 ... Tn]
//   gravity 0|1  coriolis 0|1     [friction B1 ... Bn]       rank_tol R
//   ranges Q_TOLERANCE VELOCITY_FACTOR
//   [cascade RANK_TOL MAX_ITER EPS_ABS ACTIVE_SET [TASK_WEIGHT]]  the cascade of QPs, not the
//       projector; ACTIVE_SET 1: the dual active-set engine, 0: ProxSuite's (the default)
//   [joint_limits Q_LOWER(n) Q_UPPER(n) VELOCITY(n) DECELERATION(n) PERIOD]  kept by the cascade
//   task cartesian_impedance NAME: frame F, K (9), D (9), feedforward 0|1, then its reference:
//     "part START" opens a part; "line SX SY SZ GX GY GZ T0 T1" and
//     "circle E1(3) E2(3) C(3) RADIUS PHASE T0 T1 OMEGA RAMP" are its legs
//   task rcm NAME: vector 0|1, K (m*m), D (m*m), eps E
//   task joint_compliance NAME: K (n*n), d D, and q_fixed (n) or t_latch T
//
// STATES: one tick a line, "t q1 ... qn v1 ... vn"; the ticks run in that order.
// OUTPUT: "check MALLOC NEW LIBC PINOCCHIO" (the allocation counter's self-test), then one line a
// tick: "tick I ALLOCATIONS tau_c1 ... tau_cn", ALLOCATIONS being the heap allocations made
// inside that tick's compute (every tick is counted; "after its first call" means ticks 2..N).
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <new>
#include <sstream>
#include <string>
#include <vector>

#include <execinfo.h>
#include <unistd.h>

#include <hqp/robot.hpp>
#include <hqp/tick.hpp>

using namespace hqp;

// ---------------------------------------------------------------------------------------------
// The allocation counter: malloc and its family, and every replaceable operator new, are
// interposed here (the program's definitions take the place of glibc's for the whole process,
// shared libraries included) and forward to glibc's own allocator (__libc_malloc etc.). While
// ``counting`` is on, each allocation adds one to ``allocations``.

extern "C" {
void* __libc_malloc(size_t size);
void* __libc_calloc(size_t count, size_t size);
void* __libc_realloc(void* pointer, size_t size);
void __libc_free(void* pointer);
void* __libc_memalign(size_t alignment, size_t size);
void* __libc_valloc(size_t size);
void* __libc_pvalloc(size_t size);
}

namespace counter {
std::atomic<bool> counting{false};
std::atomic<long> allocations{0};
// HQP_TRACE_ALLOCATIONS set: "tick I" before each tick, then each counted allocation's call
// stack, to stderr, "--" after each (the program's own functions are exported, so the stack
// names them; resolve the addresses with addr2line on a build with -g to see the inlined ones)
bool trace = false;
thread_local bool tracing = false;
inline void note() {
  if (!counting.load(std::memory_order_relaxed)) return;
  allocations.fetch_add(1, std::memory_order_relaxed);
  if (trace && !tracing) {
    tracing = true;
    void* frames[24];
    const int depth = backtrace(frames, 24);
    backtrace_symbols_fd(frames, depth, 2);
    write(2, "--\n", 3);
    tracing = false;
  }
}
//! The allocations ``f`` makes.
template <class F>
long count(F&& f) {
  allocations.store(0);
  counting.store(true);
  f();
  counting.store(false);
  return allocations.load();
}
}  // namespace counter

extern "C" {
void* malloc(size_t size) noexcept {
  counter::note();
  return __libc_malloc(size);
}
void* calloc(size_t count, size_t size) noexcept {
  counter::note();
  return __libc_calloc(count, size);
}
void* realloc(void* pointer, size_t size) noexcept {
  counter::note();
  return __libc_realloc(pointer, size);
}
void* reallocarray(void* pointer, size_t count, size_t size) noexcept {
  if (size && count > static_cast<size_t>(-1) / size) {
    errno = ENOMEM;
    return nullptr;
  }
  counter::note();
  return __libc_realloc(pointer, count * size);
}
void free(void* pointer) noexcept { __libc_free(pointer); }
void* memalign(size_t alignment, size_t size) noexcept {
  counter::note();
  return __libc_memalign(alignment, size);
}
void* aligned_alloc(size_t alignment, size_t size) noexcept {
  counter::note();
  return __libc_memalign(alignment, size);
}
int posix_memalign(void** out, size_t alignment, size_t size) noexcept {
  if (alignment % sizeof(void*) != 0 || (alignment & (alignment - 1)) != 0) return EINVAL;
  counter::note();
  void* pointer = __libc_memalign(alignment, size);
  if (!pointer) return ENOMEM;
  *out = pointer;
  return 0;
}
void* valloc(size_t size) noexcept {
  counter::note();
  return __libc_valloc(size);
}
void* pvalloc(size_t size) noexcept {
  counter::note();
  return __libc_pvalloc(size);
}
}

namespace {
void* allocate(std::size_t size, std::size_t alignment = 0) noexcept {
  counter::note();
  if (size == 0) size = 1;
  if (alignment <= alignof(std::max_align_t)) return __libc_malloc(size);
  return __libc_memalign(alignment, size);
}
void* allocate_or_throw(std::size_t size, std::size_t alignment = 0) {
  void* pointer = allocate(size, alignment);
  if (!pointer) throw std::bad_alloc();
  return pointer;
}
}  // namespace

void* operator new(std::size_t size) { return allocate_or_throw(size); }
void* operator new[](std::size_t size) { return allocate_or_throw(size); }
void* operator new(std::size_t size, const std::nothrow_t&) noexcept { return allocate(size); }
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept { return allocate(size); }
void* operator new(std::size_t size, std::align_val_t a) {
  return allocate_or_throw(size, static_cast<std::size_t>(a));
}
void* operator new[](std::size_t size, std::align_val_t a) {
  return allocate_or_throw(size, static_cast<std::size_t>(a));
}
void* operator new(std::size_t size, std::align_val_t a, const std::nothrow_t&) noexcept {
  return allocate(size, static_cast<std::size_t>(a));
}
void* operator new[](std::size_t size, std::align_val_t a, const std::nothrow_t&) noexcept {
  return allocate(size, static_cast<std::size_t>(a));
}
void operator delete(void* p) noexcept { __libc_free(p); }
void operator delete[](void* p) noexcept { __libc_free(p); }
void operator delete(void* p, std::size_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::size_t) noexcept { __libc_free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { __libc_free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { __libc_free(p); }
void operator delete(void* p, std::align_val_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { __libc_free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { __libc_free(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { __libc_free(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { __libc_free(p); }

namespace {

// Where the self-test's allocations escape to, so that the compiler cannot drop them.
void* volatile sink = nullptr;

//! The counter's self-test: (malloc, operator new, inside glibc, inside libpinocchio), each the
//! number of allocations counted for a known one (1, 1, 1 and at least 1).
std::vector<long> self_test(const pinocchio::Model& model) {
  std::vector<long> counts;
  counts.push_back(counter::count([] { sink = std::malloc(64); }));
  std::free(sink);
  counts.push_back(counter::count([] {
    auto* v = new std::vector<double>();
    sink = v;
  }));
  delete static_cast<std::vector<double>*>(sink);
  static char text[] = "strdup allocates with malloc inside glibc";
  char* (*volatile dup)(const char*) = &strdup;
  counts.push_back(counter::count([&] { sink = dup(text); }));
  std::free(sink);
  std::unique_ptr<pinocchio::Data> data;
  counts.push_back(counter::count([&] { data = std::make_unique<pinocchio::Data>(model); }));
  return counts;
}

// ---------------------------------------------------------------------------------------------
// The parameter file.

struct Line {
  std::string key;
  std::vector<std::string> words;
};

struct Block {
  std::string type, name;
  std::vector<Line> lines;
  const Line* find(const std::string& key) const {
    for (const auto& line : lines)
      if (line.key == key) return &line;
    return nullptr;
  }
  const Line& get(const std::string& key) const {
    if (const Line* line = find(key)) return *line;
    throw std::invalid_argument("parameters: '" + name + "' has no '" + key + "'");
  }
};

double number(const std::string& word) {
  char* end = nullptr;
  errno = 0;
  const double x = std::strtod(word.c_str(), &end);
  if (end == word.c_str() || *end != '\0' || errno == ERANGE)
    throw std::invalid_argument("not a number: '" + word + "'");
  return x;
}

Vec numbers(const Line& line, long size = -1) {
  if (size >= 0 && static_cast<long>(line.words.size()) != size)
    throw std::invalid_argument("parameters: '" + line.key + "' needs " + std::to_string(size) + " numbers, got " +
                                std::to_string(line.words.size()));
  Vec out(line.words.size());
  for (size_t i = 0; i < line.words.size(); ++i) out(static_cast<Eigen::Index>(i)) = number(line.words[i]);
  return out;
}

double scalar(const Line& line) { return numbers(line, 1)(0); }

bool flag(const Line& line) { return scalar(line) != 0.0; }

Mat square(const Line& line, int m) {
  const Vec v = numbers(line, static_cast<long>(m) * m);
  return Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(v.data(), m, m);
}

//! The file's lines: the robot and controller keys (block 0, unnamed), then the task blocks.
std::vector<Block> read_parameters(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::invalid_argument("cannot read the parameter file " + path);
  std::vector<Block> blocks(1);
  std::string text;
  while (std::getline(in, text)) {
    text = text.substr(0, text.find('#'));
    std::istringstream words(text);
    Line line;
    if (!(words >> line.key)) continue;
    for (std::string word; words >> word;) line.words.push_back(word);
    if (line.key == "task") {
      if (line.words.size() != 2) throw std::invalid_argument("parameters: 'task TYPE NAME', got '" + text + "'");
      blocks.push_back({line.words[0], line.words[1], {}});
    } else {
      blocks.back().lines.push_back(std::move(line));
    }
  }
  return blocks;
}

Vec3 vec3(const Vec& v, int at) { return v.segment<3>(at); }

PointReference point_reference(const Block& block) {
  PointReference reference;
  for (const auto& line : block.lines) {
    if (line.key == "part") {
      reference.parts.push_back({scalar(line), {}});
    } else if (line.key == "line" || line.key == "circle") {
      if (reference.parts.empty()) throw std::invalid_argument("parameters: a leg before its 'part' in " + block.name);
      Leaf leaf;
      if (line.key == "line") {
        const Vec v = numbers(line, 8);
        leaf.kind = Leaf::Kind::line;
        leaf.start = vec3(v, 0);
        leaf.delta = vec3(v, 3) - leaf.start;
        leaf.t_start = v(6);
        leaf.t_end = v(7);
      } else {
        const Vec v = numbers(line, 15);
        leaf.kind = Leaf::Kind::circle;
        leaf.e1 = vec3(v, 0);
        leaf.e2 = vec3(v, 3);
        leaf.centre = vec3(v, 6);
        leaf.radius = v(9);
        leaf.phase = v(10);
        leaf.t_start = v(11);
        leaf.t_end = v(12);
        leaf.omega = v(13);
        leaf.ramp = v(14);
      }
      reference.parts.back().legs.push_back(leaf);
    }
  }
  if (reference.parts.empty() || reference.parts.front().legs.empty())
    throw std::invalid_argument("parameters: task " + block.name + " has no reference");
  return reference;
}

std::unique_ptr<Task> make_task(const Block& block, int n) {
  if (block.type == "cartesian_impedance") {
    return std::make_unique<CartesianImpedance>(block.name, block.get("frame").words.at(0), square(block.get("K"), 3),
                                                square(block.get("D"), 3), flag(block.get("feedforward")),
                                                point_reference(block));
  }
  if (block.type == "rcm") {
    const bool vector = flag(block.get("vector"));
    const int m = vector ? 2 : 1;
    return std::make_unique<Rcm>(block.name, vector, square(block.get("K"), m), square(block.get("D"), m),
                                 scalar(block.get("eps")));
  }
  if (block.type == "joint_compliance") {
    std::optional<Vec> q_fixed;
    std::optional<double> t_latch;
    if (const Line* line = block.find("q_fixed")) q_fixed = numbers(*line, n);
    if (const Line* line = block.find("t_latch")) t_latch = scalar(*line);
    return std::make_unique<JointCompliance>(block.name, square(block.get("K"), n), scalar(block.get("d")),
                                             std::move(q_fixed), t_latch);
  }
  throw std::invalid_argument("parameters: task type '" + block.type + "' is not built by this program");
}

constexpr double kDegree = M_PI / 180.0;  // (numpy's deg2rad: x * (pi / 180))

struct Controller {
  Robot robot;
  std::unique_ptr<Tick> tick;
};

Controller build(const std::vector<Block>& blocks) {
  const Block& top = blocks.front();
  RobotOptions options;
  options.base_position = numbers(top.get("base_position"), 3);
  options.base_rpy = numbers(top.get("base_rpy_deg"), 3) * kDegree;
  options.tool_length = scalar(top.get("tool_length"));
  options.armature = numbers(top.get("armature"));
  if (const Line* line = top.find("model_error")) {
    const Vec v = numbers(*line, 2);
    options.mass_scale = v(0);
    options.inertia_scale = v(1);
  }
  Controller c;
  c.robot = load_robot(top.get("mjcf").words.at(0), options);
  const Robot& robot = c.robot;
  const int n = robot.model.nv;

  std::vector<std::string> frames = {kToolTip, kFlange};
  for (size_t i = 1; i < blocks.size(); ++i)
    if (const Line* frame = blocks[i].find("frame")) frames.push_back(frame->words.at(0));
  std::optional<Vec3> trocar;
  if (const Line* line = top.find("trocar")) trocar = Vec3(numbers(*line, 3));
  Model model(robot.model, frames, robot.tool_length, trocar);

  // the torque box (hqp.build.torque_limits): the data sheet's limits, or per_joint, times scale
  const Line* per_joint = top.find("torque_per_joint");
  const Vec limit = scalar(top.get("torque_scale")) * (per_joint ? numbers(*per_joint, n) : robot.torque_limits);
  std::optional<Vec> friction;
  if (const Line* line = top.find("friction")) friction = numbers(*line, n);
  c.tick = std::make_unique<Tick>(std::move(model), -limit, limit, flag(top.get("gravity")), flag(top.get("coriolis")),
                                  friction, scalar(top.get("rank_tol")));
  // the measurements the tick accepts (hqp.runtime.controller.JointRanges)
  const Vec ranges = numbers(top.get("ranges"), 2);
  c.tick->set_ranges(robot.q_lower.array() - ranges(0), robot.q_upper.array() + ranges(0),
                     ranges(1) * robot.velocity_limits);
  for (size_t i = 1; i < blocks.size(); ++i) c.tick->add(make_task(blocks[i], n));
  // the cascade in place of the projector: "cascade RANK_TOL MAX_ITER EPS_ABS ACTIVE_SET [TASK_WEIGHT]",
  // and the joint limits it keeps: "joint_limits Q_LOWER Q_UPPER VELOCITY DECELERATION PERIOD"
  if (const Line* line = top.find("cascade")) {
    const Vec v = numbers(*line);
    if (v.size() != 4 && v.size() != 5)
      throw std::invalid_argument("parameters: 'cascade RANK_TOL MAX_ITER EPS_ABS ACTIVE_SET [TASK_WEIGHT]'");
    CascadeSettings settings{v(0), static_cast<int>(v(1)), v(2), std::nullopt, v(3) != 0.0};
    if (v.size() == 5) settings.task_weight = v(4);
    c.tick->set_cascade(settings);
  }
  if (const Line* line = top.find("joint_limits")) {
    const Vec v = numbers(*line, 4 * n + 1);
    c.tick->set_joint_limits(
        JointLimits(v.segment(0, n), v.segment(n, n), v.segment(2 * n, n), v.segment(3 * n, n), v(4 * n)));
  }
  return c;
}

std::vector<Vec> read_states(const std::string& path, int n) {
  std::ifstream in(path);
  if (!in) throw std::invalid_argument("cannot read the state file " + path);
  std::vector<Vec> states;
  std::string text;
  while (std::getline(in, text)) {
    std::istringstream words(text);
    Line line{"state", {}};
    for (std::string word; words >> word;) line.words.push_back(word);
    if (line.words.empty()) continue;
    states.push_back(numbers(line, 1 + 2 * n));
  }
  return states;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::cerr << "usage: " << argv[0] << " PARAMETERS STATES OUTPUT\n";
    return 2;
  }
  try {
    if (std::getenv("HQP_TRACE_ALLOCATIONS")) {
      void* frames[2];
      backtrace(frames, 2);  // (its first call loads libgcc, allocating: not while counting)
      counter::trace = true;
    }
    Controller c = build(read_parameters(argv[1]));
    Tick& tick = *c.tick;
    const int n = c.robot.model.nv;
    const std::vector<long> check = self_test(c.robot.model);
    const std::vector<Vec> states = read_states(argv[2], n);

    std::vector<long> allocations;
    std::vector<Vec> torques;
    for (size_t i = 0; i < states.size(); ++i) {
      const Vec& s = states[i];
      const double t = s(0);
      const Vec q = s.segment(1, n), v = s.segment(1 + n, n);
      if (!tick.accepts(q, v)) throw std::invalid_argument("state " + std::to_string(i + 1) + " is out of range");
      if (counter::trace) dprintf(2, "tick %zu\n", i + 1);
      allocations.push_back(counter::count([&] { tick.compute(t, q, v); }));
      torques.push_back(tick.tau_c());
    }

    std::ofstream out(argv[3]);
    out.precision(17);
    out << "check";
    for (long k : check) out << ' ' << k;
    out << '\n';
    for (size_t i = 0; i < torques.size(); ++i) {
      out << "tick " << i + 1 << ' ' << allocations[i];
      for (int j = 0; j < n; ++j) out << ' ' << torques[i](j);
      out << '\n';
    }
    if (!out) throw std::runtime_error(std::string("cannot write ") + argv[3]);
    if (check[0] != 1 || check[1] != 1 || check[2] != 1 || check[3] < 1) {
      std::cerr << "the allocation counter failed its self-test (" << check[0] << ", " << check[1] << ", " << check[2]
                << ", " << check[3] << ")\n";
      return 3;
    }
  } catch (const std::exception& error) {
    std::cerr << "paper_controller: " << error.what() << '\n';
    return 1;
  }
  return 0;
}
