#include "coordinator/job_store.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "tests/support/run_command.h"
#include "tests/support/scratch_dir.h"

namespace pb {
namespace {

using ::pb::test_support::RunCommand;
using ::pb::test_support::ScratchDir;
using ::testing::HasSubstr;

constexpr EditState kStates[] = {EditState::kQueued, EditState::kRunning, EditState::kSucceeded,
                                 EditState::kFailed, EditState::kCancelled};

int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// Everything a caller sets; the timestamps belong to the store.
auto Fields(const JobRecord& r) {
  return std::tie(r.id, r.state, r.config_json, r.mesh_file, r.out_dir, r.step, r.total_steps,
                  r.error, r.renderer, r.attempts, r.cancel_requested);
}

JobRecord Job(int i, EditState state = EditState::kQueued) {
  JobRecord r;
  r.id = "job-" + std::to_string(i);
  r.state = state;
  r.config_json = "{\"prompt\": \"a hat number " + std::to_string(i) + "\"}";
  r.mesh_file = "meshes/m" + std::to_string(i) + ".obj";
  r.out_dir = "out/job-" + std::to_string(i);
  r.step = i % 7;
  r.total_steps = 100 + i;
  r.attempts = i % 3;
  return r;
}

std::vector<std::string> Ids(const std::vector<JobRecord>& records) {
  std::vector<std::string> ids;
  for (const JobRecord& r : records) ids.push_back(r.id);
  return ids;
}

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The sqlite3 shell reads our file independently of our code.
std::string Sqlite3Shell(const std::string& path, const std::string& sql, int* status) {
  RunCommand("command -v sqlite3", status);
  if (*status != 0) return "sqlite3 (Debian package sqlite3) is missing: run tools/setup";
  return RunCommand("sqlite3 '" + path + "' \"" + sql + "\"", status);
}

class JobStoreTest : public ::testing::Test {
 protected:
  std::string DbPath() const { return dir_ / "jobs.db"; }

  std::unique_ptr<JobStore> OpenOrDie() {
    absl::StatusOr<std::unique_ptr<JobStore>> store = JobStore::Open(DbPath());
    EXPECT_TRUE(store.ok()) << store.status();
    return store.ok() ? std::move(store).value() : nullptr;
  }

  ScratchDir dir_;
};

TEST(EditStateTest, NamesRoundTripAndTerminalStatesArePartitioned) {
  std::vector<std::string> names;
  for (EditState state : kStates) {
    names.push_back(EditStateName(state));
    EXPECT_EQ(ParseEditState(EditStateName(state)), state);
  }
  EXPECT_THAT(names,
              ::testing::ElementsAre("queued", "running", "succeeded", "failed", "cancelled"));
  EXPECT_FALSE(IsTerminal(EditState::kQueued));
  EXPECT_FALSE(IsTerminal(EditState::kRunning));
  EXPECT_TRUE(IsTerminal(EditState::kSucceeded));
  EXPECT_TRUE(IsTerminal(EditState::kFailed));
  EXPECT_TRUE(IsTerminal(EditState::kCancelled));
  EXPECT_EQ(ParseEditState("Queued"), std::nullopt);
  EXPECT_EQ(ParseEditState(""), std::nullopt);
}

TEST_F(JobStoreTest, InsertThenGetRoundTripsEveryField) {
  auto store = OpenOrDie();
  ASSERT_NE(store, nullptr);
  JobRecord r;
  r.id = "id with 'quotes', \"double\" and ; DROP TABLE jobs; --";
  r.state = EditState::kFailed;
  r.config_json = "{\"prompt\": \"a \\\"gold\\\" crown\",\n \"x\": 'y'}\r\n\ttab";
  r.mesh_file = "meshes/K\xC3\xB6nig \xE7\x8E\x8B\xF0\x9F\x91\x91.obj";  // König 王👑
  r.out_dir = std::string("out/nul\0inside", 14);
  r.step = 123456;
  r.total_steps = 2147483647;
  r.error = "line 1\nline 2 \xE2\x80\x94 with a dash";
  r.renderer = "[::1]:50051";
  r.attempts = 3;
  r.cancel_requested = true;
  r.created_ms = 17;  // the store sets its own
  r.updated_ms = 18;

  const int64_t before = NowMs();
  ASSERT_TRUE(store->Insert(r).ok());
  const int64_t after = NowMs();

  absl::StatusOr<JobRecord> back = store->Get(r.id);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(Fields(*back), Fields(r));
  EXPECT_EQ(back->out_dir.size(), 14u);
  EXPECT_GE(back->created_ms, before);
  EXPECT_LE(back->created_ms, after);
  EXPECT_EQ(back->updated_ms, back->created_ms);
}

TEST_F(JobStoreTest, EmptyStringsAndDefaultsRoundTrip) {
  auto store = OpenOrDie();
  ASSERT_NE(store, nullptr);
  JobRecord r;
  r.id = "plain";
  ASSERT_TRUE(store->Insert(r).ok());
  absl::StatusOr<JobRecord> back = store->Get("plain");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(Fields(*back), Fields(r));
}

TEST_F(JobStoreTest, TakenIdIsAlreadyExistsAndKeepsTheFirstRow) {
  auto store = OpenOrDie();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->Insert(Job(1)).ok());
  JobRecord again = Job(2);
  again.id = Job(1).id;
  const absl::Status status = store->Insert(again);
  EXPECT_EQ(status.code(), absl::StatusCode::kAlreadyExists) << status;
  EXPECT_THAT(status.message(), HasSubstr("job-1"));
  absl::StatusOr<JobRecord> back = store->Get("job-1");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(Fields(*back), Fields(Job(1)));
}

TEST_F(JobStoreTest, UnknownIdIsNotFoundNamingIt) {
  auto store = OpenOrDie();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->Insert(Job(1)).ok());
  const absl::Status get = store->Get("ghost-7").status();
  EXPECT_EQ(get.code(), absl::StatusCode::kNotFound) << get;
  EXPECT_THAT(get.message(), HasSubstr("ghost-7"));
  JobRecord ghost = Job(1);
  ghost.id = "ghost-8";
  const absl::Status update = store->Update(ghost);
  EXPECT_EQ(update.code(), absl::StatusCode::kNotFound) << update;
  EXPECT_THAT(update.message(), HasSubstr("ghost-8"));
  const absl::Status progress = store->UpdateProgress("ghost-9", 4);
  EXPECT_EQ(progress.code(), absl::StatusCode::kNotFound) << progress;
  EXPECT_THAT(progress.message(), HasSubstr("ghost-9"));
  // A miss must not have touched the real row.
  absl::StatusOr<JobRecord> back = store->Get("job-1");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(Fields(*back), Fields(Job(1)));
}

TEST_F(JobStoreTest, EmptyIdIsRejected) {
  auto store = OpenOrDie();
  ASSERT_NE(store, nullptr);
  JobRecord r = Job(1);
  r.id = "";
  EXPECT_EQ(store->Insert(r).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(store->Update(r).code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(JobStoreTest, UpdateReplacesEveryFieldButCreation) {
  auto store = OpenOrDie();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->Insert(Job(1)).ok());
  absl::StatusOr<JobRecord> inserted = store->Get("job-1");
  ASSERT_TRUE(inserted.ok()) << inserted.status();

  JobRecord changed = Job(1);
  changed.state = EditState::kCancelled;
  changed.config_json = "{}";
  changed.mesh_file = "";
  changed.out_dir = "elsewhere";
  changed.step = 99;
  changed.total_steps = 99;
  changed.error = "cancelled by user";
  changed.renderer = "10.0.0.2:7000";
  changed.attempts = 5;
  changed.cancel_requested = true;
  changed.created_ms = 1;  // ignored: creation time is the store's
  ASSERT_TRUE(store->Update(changed).ok());

  absl::StatusOr<JobRecord> back = store->Get("job-1");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(Fields(*back), Fields(changed));
  EXPECT_EQ(back->created_ms, inserted->created_ms);
  EXPECT_GE(back->updated_ms, inserted->updated_ms);
}

TEST_F(JobStoreTest, UpdateProgressChangesOnlyTheStep) {
  auto store = OpenOrDie();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->Insert(Job(3, EditState::kRunning)).ok());
  ASSERT_TRUE(store->Insert(Job(4, EditState::kRunning)).ok());
  for (int step = 1; step <= 50; ++step) ASSERT_TRUE(store->UpdateProgress("job-3", step).ok());

  absl::StatusOr<JobRecord> back = store->Get("job-3");
  ASSERT_TRUE(back.ok()) << back.status();
  JobRecord expected = Job(3, EditState::kRunning);
  expected.step = 50;
  EXPECT_EQ(Fields(*back), Fields(expected));
  EXPECT_GE(back->updated_ms, back->created_ms);
  absl::StatusOr<JobRecord> other = store->Get("job-4");
  ASSERT_TRUE(other.ok()) << other.status();
  EXPECT_EQ(Fields(*other), Fields(Job(4, EditState::kRunning)));
}

TEST_F(JobStoreTest, RowsSurviveCloseAndReopenAndAreSeenByASecondStore) {
  {
    auto store = OpenOrDie();
    ASSERT_NE(store, nullptr);
    for (int i = 0; i < 3; ++i) ASSERT_TRUE(store->Insert(Job(i)).ok());
    JobRecord done = Job(1, EditState::kSucceeded);
    done.step = done.total_steps;
    ASSERT_TRUE(store->Update(done).ok());
  }
  auto first = OpenOrDie();
  ASSERT_NE(first, nullptr);
  for (int i = 0; i < 3; ++i) {
    absl::StatusOr<JobRecord> back = first->Get(Job(i).id);
    ASSERT_TRUE(back.ok()) << back.status();
    JobRecord expected = i == 1 ? Job(1, EditState::kSucceeded) : Job(i);
    if (i == 1) expected.step = expected.total_steps;
    EXPECT_EQ(Fields(*back), Fields(expected));
  }
  // Two open connections: a write through one is visible through the other at once.
  auto second = OpenOrDie();
  ASSERT_NE(second, nullptr);
  ASSERT_TRUE(first->Insert(Job(10)).ok());
  absl::StatusOr<JobRecord> seen = second->Get("job-10");
  ASSERT_TRUE(seen.ok()) << seen.status();
  EXPECT_EQ(Fields(*seen), Fields(Job(10)));
}

TEST_F(JobStoreTest, KilledWriterLeavesAReadableStoreWithItsCommittedRows) {
  constexpr int kAcked = 40;
  int acks[2];
  ASSERT_EQ(pipe(acks), 0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    // Writes until killed, acknowledging each job once Insert and UpdateProgress returned.
    close(acks[0]);
    absl::StatusOr<std::unique_ptr<JobStore>> store = JobStore::Open(DbPath());
    if (!store.ok()) _exit(2);
    for (int i = 0;; ++i) {
      JobRecord r = Job(i);
      if (!(*store)->Insert(r).ok()) _exit(3);
      if (!(*store)->UpdateProgress(r.id, r.step + 1).ok()) _exit(4);
      if (write(acks[1], &i, sizeof i) != sizeof i) _exit(5);
    }
  }
  close(acks[1]);
  int last = -1;
  for (int i; last + 1 < kAcked && read(acks[0], &i, sizeof i) == sizeof i;) last = i;
  kill(child, SIGKILL);
  int wait_status = 0;
  ASSERT_EQ(waitpid(child, &wait_status, 0), child);
  close(acks[0]);
  ASSERT_TRUE(WIFSIGNALED(wait_status) && WTERMSIG(wait_status) == SIGKILL)
      << "the writer stopped by itself, exit code "
      << (WIFEXITED(wait_status) ? WEXITSTATUS(wait_status) : -1);
  ASSERT_EQ(last + 1, kAcked);

  auto store = OpenOrDie();
  ASSERT_NE(store, nullptr);
  absl::StatusOr<std::vector<JobRecord>> all = store->List(std::nullopt, 1 << 20);
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_GE(all->size(), static_cast<size_t>(kAcked));
  // Newest first, no holes: the rows are exactly jobs 0..n-1, each whole. The newest may have
  // been killed between its insert and its progress update.
  const int n = static_cast<int>(all->size());
  for (int k = 0; k < n; ++k) {
    const int i = n - 1 - k;
    JobRecord expected = Job(i);
    if (i < kAcked || (*all)[k].step != expected.step) expected.step += 1;
    EXPECT_EQ(Fields((*all)[k]), Fields(expected)) << "row " << k;
  }
  ASSERT_TRUE(store->Insert(Job(n)).ok());

  int status = 0;
  const std::string check = Sqlite3Shell(DbPath(), "PRAGMA integrity_check", &status);
  ASSERT_EQ(status, 0) << check;
  EXPECT_EQ(check, "ok\n");
}

TEST_F(JobStoreTest, ListPagesNewestFirst) {
  auto store = OpenOrDie();
  ASSERT_NE(store, nullptr);
  constexpr int kJobs = 11;
  std::vector<std::string> newest_first;
  for (int i = 0; i < kJobs; ++i) {
    ASSERT_TRUE(store->Insert(Job(i)).ok());
    newest_first.insert(newest_first.begin(), Job(i).id);
  }
  // Updating an old job must not move it: order is submission order.
  ASSERT_TRUE(store->Update(Job(0, EditState::kRunning)).ok());

  for (int page_size : {1, 3, 4, kJobs, kJobs + 5}) {
    std::vector<std::string> paged;
    std::string before;
    for (int pages = 0; pages <= kJobs + 1; ++pages) {
      absl::StatusOr<std::vector<JobRecord>> page = store->List(std::nullopt, page_size, before);
      ASSERT_TRUE(page.ok()) << page.status();
      ASSERT_LE(page->size(), static_cast<size_t>(page_size));
      if (page->empty()) break;
      for (const std::string& id : Ids(*page)) paged.push_back(id);
      before = page->back().id;
    }
    EXPECT_EQ(paged, newest_first) << "page size " << page_size;
  }
}

TEST_F(JobStoreTest, ListFiltersByStateAndPagesWithinIt) {
  auto store = OpenOrDie();
  ASSERT_NE(store, nullptr);
  std::map<EditState, std::vector<std::string>> newest_first;
  for (int i = 0; i < 20; ++i) {
    const EditState state = kStates[(i * 3) % 5];
    ASSERT_TRUE(store->Insert(Job(i, state)).ok());
    newest_first[state].insert(newest_first[state].begin(), Job(i).id);
  }
  for (EditState state : kStates) {
    std::vector<std::string> paged;
    std::string before;
    for (;;) {
      absl::StatusOr<std::vector<JobRecord>> page = store->List(state, 2, before);
      ASSERT_TRUE(page.ok()) << page.status();
      if (page->empty()) break;
      for (const JobRecord& r : *page) EXPECT_EQ(r.state, state) << r.id;
      for (const std::string& id : Ids(*page)) paged.push_back(id);
      before = page->back().id;
    }
    EXPECT_EQ(paged, newest_first[state]) << EditStateName(state);
  }
  // The page start may be a job of another state: it only marks a point in submission order.
  absl::StatusOr<std::vector<JobRecord>> after_19 = store->List(EditState::kQueued, 100, "job-19");
  ASSERT_TRUE(after_19.ok()) << after_19.status();
  std::vector<std::string> expected = newest_first[EditState::kQueued];
  expected.erase(std::remove(expected.begin(), expected.end(), "job-19"), expected.end());
  EXPECT_EQ(Ids(*after_19), expected);
}

TEST_F(JobStoreTest, ListRejectsBadLimitAndUnknownPageStart) {
  auto store = OpenOrDie();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->Insert(Job(0)).ok());
  EXPECT_EQ(store->List(std::nullopt, 0).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(store->List(std::nullopt, -3).status().code(), absl::StatusCode::kInvalidArgument);
  const absl::Status unknown = store->List(std::nullopt, 5, "nope").status();
  EXPECT_EQ(unknown.code(), absl::StatusCode::kNotFound) << unknown;
  EXPECT_THAT(unknown.message(), HasSubstr("nope"));
}

TEST_F(JobStoreTest, UnfinishedAreQueuedAndRunningInSubmissionOrder) {
  auto store = OpenOrDie();
  ASSERT_NE(store, nullptr);
  std::vector<std::string> expected;
  for (int i = 0; i < 12; ++i) {
    const EditState state = kStates[i % 5];
    ASSERT_TRUE(store->Insert(Job(i, state)).ok());
    if (!IsTerminal(state)) expected.push_back(Job(i).id);
  }
  // The oldest job touched last still comes first; a finished one drops out.
  ASSERT_TRUE(store->UpdateProgress("job-0", 42).ok());
  ASSERT_TRUE(store->Update(Job(1, EditState::kSucceeded)).ok());
  expected.erase(std::find(expected.begin(), expected.end(), "job-1"));

  absl::StatusOr<std::vector<JobRecord>> unfinished = store->Unfinished();
  ASSERT_TRUE(unfinished.ok()) << unfinished.status();
  EXPECT_EQ(Ids(*unfinished), expected);
  for (const JobRecord& r : *unfinished) EXPECT_FALSE(IsTerminal(r.state)) << r.id;
}

TEST_F(JobStoreTest, CountByStateListsEveryState) {
  auto store = OpenOrDie();
  ASSERT_NE(store, nullptr);
  absl::StatusOr<std::map<EditState, int>> empty = store->CountByState();
  ASSERT_TRUE(empty.ok()) << empty.status();
  EXPECT_EQ(empty->size(), 5u);
  for (const auto& [state, n] : *empty) EXPECT_EQ(n, 0) << EditStateName(state);

  std::map<EditState, int> expected;
  for (EditState state : kStates) expected[state] = 0;
  for (int i = 0; i < 9; ++i) {
    const EditState state = i < 4   ? EditState::kQueued
                            : i < 6 ? EditState::kFailed
                                    : EditState::kSucceeded;
    ASSERT_TRUE(store->Insert(Job(i, state)).ok());
    ++expected[state];
  }
  absl::StatusOr<std::map<EditState, int>> counts = store->CountByState();
  ASSERT_TRUE(counts.ok()) << counts.status();
  EXPECT_EQ(*counts, expected);
}

TEST_F(JobStoreTest, ConcurrentWritersThroughOneStoreLoseNothing) {
  auto store = OpenOrDie();
  ASSERT_NE(store, nullptr);
  constexpr int kThreads = 6;
  constexpr int kJobsEach = 30;
  constexpr int kSteps = 5;
  std::atomic<int> failures{0};
  std::atomic<bool> writing{true};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int j = 0; j < kJobsEach; ++j) {
        const JobRecord r = Job(t * kJobsEach + j, EditState::kRunning);
        if (!store->Insert(r).ok()) ++failures;
        for (int s = 1; s <= kSteps; ++s)
          if (!store->UpdateProgress(r.id, s).ok()) ++failures;
      }
    });
  }
  // A reader alongside sees consistent snapshots: counts never shrink.
  std::thread reader([&] {
    int seen = 0;
    while (writing) {
      absl::StatusOr<std::map<EditState, int>> counts = store->CountByState();
      absl::StatusOr<std::vector<JobRecord>> page = store->List(std::nullopt, 10);
      if (!counts.ok() || !page.ok() || (*counts)[EditState::kRunning] < seen) ++failures;
      if (counts.ok()) seen = (*counts)[EditState::kRunning];
    }
  });
  for (std::thread& thread : threads) thread.join();
  writing = false;
  reader.join();
  EXPECT_EQ(failures, 0);

  absl::StatusOr<std::vector<JobRecord>> all = store->Unfinished();
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_EQ(all->size(), static_cast<size_t>(kThreads * kJobsEach));
  for (const JobRecord& r : *all) EXPECT_EQ(r.step, kSteps) << r.id;
}

TEST_F(JobStoreTest, ConcurrentWritersThroughTwoConnectionsWaitForEachOther) {
  auto a = OpenOrDie();
  auto b = OpenOrDie();
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  constexpr int kJobsEach = 60;
  std::atomic<int> failures{0};
  auto write = [&](JobStore* store, int first) {
    for (int i = first; i < first + kJobsEach; ++i) {
      if (!store->Insert(Job(i)).ok()) ++failures;
      if (!store->UpdateProgress(Job(i).id, 1000 + i).ok()) ++failures;
    }
  };
  std::thread ta(write, a.get(), 0);
  std::thread tb(write, b.get(), kJobsEach);
  ta.join();
  tb.join();
  EXPECT_EQ(failures, 0);
  for (JobStore* store : {a.get(), b.get()}) {
    absl::StatusOr<std::vector<JobRecord>> all = store->List(std::nullopt, 10 * kJobsEach);
    ASSERT_TRUE(all.ok()) << all.status();
    ASSERT_EQ(all->size(), static_cast<size_t>(2 * kJobsEach));
    for (const JobRecord& r : *all) EXPECT_EQ("job-" + std::to_string(r.step - 1000), r.id);
  }
}

TEST_F(JobStoreTest, GarbageFileIsRefusedAndLeftAlone) {
  std::string garbage;
  for (int i = 0; i < 200; ++i)
    garbage += "this is not a database, line " + std::to_string(i) + "\n";
  const std::string path = dir_.Write("jobs.db", garbage);
  absl::StatusOr<std::unique_ptr<JobStore>> store = JobStore::Open(path);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kDataLoss) << store.status();
  EXPECT_THAT(store.status().message(), HasSubstr(path));
  EXPECT_THAT(store.status().message(), HasSubstr("not a database"));
  EXPECT_EQ(Slurp(path), garbage);
}

TEST_F(JobStoreTest, NewerSchemaVersionIsRefused) {
  ASSERT_NE(OpenOrDie(), nullptr);
  int status = 0;
  const std::string out = Sqlite3Shell(DbPath(), "PRAGMA user_version = 9", &status);
  ASSERT_EQ(status, 0) << out;
  absl::StatusOr<std::unique_ptr<JobStore>> store = JobStore::Open(DbPath());
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition) << store.status();
  EXPECT_THAT(store.status().message(), HasSubstr(DbPath()));
  EXPECT_THAT(store.status().message(), HasSubstr("schema version 9"));
}

TEST_F(JobStoreTest, OtherSqliteDatabaseIsRefused) {
  int status = 0;
  const std::string out = Sqlite3Shell(DbPath(), "CREATE TABLE photos (name TEXT)", &status);
  ASSERT_EQ(status, 0) << out;
  absl::StatusOr<std::unique_ptr<JobStore>> store = JobStore::Open(DbPath());
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition) << store.status();
  EXPECT_THAT(store.status().message(), HasSubstr(DbPath()));
  const std::string tables = Sqlite3Shell(DbPath(), "SELECT name FROM sqlite_master", &status);
  EXPECT_EQ(tables, "photos\n");
}

TEST_F(JobStoreTest, MissingFolderIsAnErrorNamingThePath) {
  const std::string path = dir_ / "no/such/folder/jobs.db";
  absl::StatusOr<std::unique_ptr<JobStore>> store = JobStore::Open(path);
  ASSERT_FALSE(store.ok());
  EXPECT_THAT(store.status().message(), HasSubstr(path));
}

}  // namespace
}  // namespace pb
