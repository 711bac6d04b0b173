-- index app_sessions_by_participant
CREATE INDEX app_sessions_by_participant ON app_sessions (participant, started_at);
-- index dynamic_runs_by_campaign
CREATE INDEX dynamic_runs_by_campaign ON dynamic_runs (campaign_id, experiment, planner, input);
-- index metrics_by_experiment
CREATE INDEX metrics_by_experiment ON metrics (experiment_id, planner, metric);
-- index runs_by_campaign
CREATE INDEX runs_by_campaign ON runs (campaign_id, experiment_id, planner);
-- table app_repetitions
CREATE TABLE app_repetitions (
        id INTEGER PRIMARY KEY,
        app_session_id INTEGER NOT NULL REFERENCES app_sessions(id) ON DELETE CASCADE,
        exercise TEXT NOT NULL,                   -- e.g. track, left, right
        count INTEGER NOT NULL,                   -- 1, 2, ...: the repetition's number within the exercise
        at REAL NOT NULL,                         -- Unix time the repetition was reported done
        UNIQUE (app_session_id, exercise, count)
    );
-- table app_sessions
CREATE TABLE app_sessions (
        id INTEGER PRIMARY KEY,
        session_key TEXT NOT NULL UNIQUE,         -- the app's session id
        participant TEXT NOT NULL,                -- anonymous participant id (no name, no e-mail)
        campaign_id INTEGER REFERENCES campaigns(id) ON DELETE SET NULL,  -- the live campaign it ran beside
        started_at REAL NOT NULL,                 -- Unix time
        ended_at REAL,                            -- Unix time; NULL while it runs
        info TEXT NOT NULL DEFAULT '{}'           -- JSON: app version, device, ...
    );
-- table campaigns
CREATE TABLE campaigns (
        id INTEGER PRIMARY KEY,
        name TEXT NOT NULL,
        config_hash TEXT NOT NULL UNIQUE,         -- sha256 of the scenario and the options that change results
        scenario TEXT NOT NULL,                   -- JSON of the validated scenario
        source TEXT NOT NULL,                     -- the scenario file's path (or built-in name)
        seed INTEGER NOT NULL,
        reuse_roadmap INTEGER NOT NULL,
        runs_requested INTEGER NOT NULL,
        created_at TEXT NOT NULL,
        updated_at TEXT NOT NULL
    , kind TEXT NOT NULL DEFAULT 'static');
-- table dynamic_plans
CREATE TABLE dynamic_plans (
        run_id INTEGER PRIMARY KEY REFERENCES runs(id) ON DELETE CASCADE,
        dynamic_run_id INTEGER NOT NULL REFERENCES dynamic_runs(id) ON DELETE CASCADE,
        sequence INTEGER NOT NULL,                -- execution sequence within the live run
        mode INTEGER NOT NULL,                    -- 1 operator tracking, 2 reaching task
        target TEXT NOT NULL,                     -- track | left | right | external
        input TEXT NOT NULL,
        scene_time REAL NOT NULL,                 -- scene time the plan was requested, seconds
        wall_start REAL NOT NULL,                 -- Unix time the plan started
        wall_end REAL NOT NULL,                   -- Unix time its execution ended (or the plan, if not executed)
        outcome TEXT NOT NULL,                    -- completed | stopped | not_executed
        replan_of INTEGER,                        -- sequence of the stopped plan this one replaces
        record TEXT NOT NULL,                     -- JSON: the whole plan record, safety figures included
        UNIQUE (dynamic_run_id, sequence)
    );
-- table dynamic_runs
CREATE TABLE dynamic_runs (
        id INTEGER PRIMARY KEY,
        campaign_id INTEGER NOT NULL REFERENCES campaigns(id) ON DELETE CASCADE,
        experiment_id INTEGER NOT NULL REFERENCES experiments(id) ON DELETE CASCADE,
        planner_config_id INTEGER NOT NULL REFERENCES planner_configs(id),
        session_id INTEGER REFERENCES sessions(id) ON DELETE SET NULL,
        run_key TEXT NOT NULL UNIQUE,             -- the loop's run id
        kind TEXT NOT NULL,                       -- dynamic | live
        experiment TEXT NOT NULL,                 -- the paper's experiment (E1, E2, E3)
        planner TEXT NOT NULL,
        input TEXT NOT NULL,                      -- depth | pointcloud | ground_truth
        seed INTEGER NOT NULL,
        state TEXT NOT NULL DEFAULT 'running',    -- running | finished | interrupted | failed
        started_at TEXT NOT NULL,
        finished_at TEXT,
        info TEXT NOT NULL,                       -- JSON: the loop's resolved config and where it ran
        summary TEXT                              -- JSON: the run's summary (update rates, ...), once it ended
    );
-- table experiments
CREATE TABLE experiments (
        id INTEGER PRIMARY KEY,
        campaign_id INTEGER NOT NULL REFERENCES campaigns(id) ON DELETE CASCADE,
        name TEXT NOT NULL,
        scene_type TEXT NOT NULL,                 -- 'static' for campaigns
        posture TEXT NOT NULL,                    -- person posture (E1, E2, E3)
        robot TEXT NOT NULL,
        time_limit REAL NOT NULL,                 -- seconds per run
        scene TEXT NOT NULL,                      -- JSON: person placement, table, attached bodies, grid, pipeline
        queries TEXT NOT NULL,                    -- JSON: per query its start joints (resolved) and goal
        config_hash TEXT NOT NULL,
        provenance TEXT NOT NULL,                 -- JSON of the session that registered the experiment
        created_at TEXT NOT NULL,
        UNIQUE (campaign_id, name)
    );
-- table meta
CREATE TABLE meta (
        key TEXT PRIMARY KEY,
        value TEXT NOT NULL
    );
-- table metrics
CREATE TABLE metrics (
        id INTEGER PRIMARY KEY,
        run_id INTEGER NOT NULL REFERENCES runs(id) ON DELETE CASCADE,
        experiment_id INTEGER NOT NULL REFERENCES experiments(id) ON DELETE CASCADE,
        execution_sequence INTEGER NOT NULL,      -- run index within (experiment, query, planner)
        planner TEXT NOT NULL,
        metric TEXT NOT NULL,
        value REAL,
        UNIQUE (run_id, metric)
    );
-- table planner_configs
CREATE TABLE planner_configs (
        id INTEGER PRIMARY KEY,
        planner TEXT NOT NULL,                    -- OMPL planner name
        settings TEXT NOT NULL,                   -- JSON of the resolved config (every parameter)
        config_hash TEXT NOT NULL UNIQUE
    );
-- table runs
CREATE TABLE runs (
        id INTEGER PRIMARY KEY,
        campaign_id INTEGER NOT NULL REFERENCES campaigns(id) ON DELETE CASCADE,
        experiment_id INTEGER NOT NULL REFERENCES experiments(id) ON DELETE CASCADE,
        planner_config_id INTEGER NOT NULL REFERENCES planner_configs(id),
        session_id INTEGER REFERENCES sessions(id) ON DELETE SET NULL,
        planner TEXT NOT NULL,                    -- label in the scenario
        query TEXT NOT NULL,
        run_index INTEGER NOT NULL,
        seed INTEGER NOT NULL,
        status INTEGER NOT NULL,                  -- OMPL status enum value
        status_name TEXT NOT NULL,
        reason TEXT NOT NULL,
        solved INTEGER NOT NULL,                  -- 0/1
        correct INTEGER NOT NULL,                 -- 0/1
        time_total REAL NOT NULL,                 -- T = ppt + it + st + pt, seconds
        time_plan REAL NOT NULL,
        time_interpolate REAL NOT NULL,
        time_simplify REAL NOT NULL,
        time_process REAL NOT NULL,
        length REAL,                              -- NULL when there is no path
        smoothness REAL,
        clearance_mean REAL,
        clearance_min REAL,
        tcp_length REAL,
        waypoints INTEGER NOT NULL,
        dof INTEGER NOT NULL,
        joint_path BLOB,
        tcp_path BLOB,
        roadmap TEXT,                             -- fresh | reused | NULL
        extra TEXT NOT NULL,                      -- JSON
        worker TEXT NOT NULL,
        started_at REAL NOT NULL,
        wall_s REAL NOT NULL,
        recorded_at TEXT NOT NULL,
        UNIQUE (experiment_id, query, planner, run_index)
    );
-- table sessions
CREATE TABLE sessions (
        id INTEGER PRIMARY KEY,
        campaign_id INTEGER REFERENCES campaigns(id) ON DELETE CASCADE,
        started_at TEXT NOT NULL,
        finished_at TEXT,
        state TEXT NOT NULL DEFAULT 'running',    -- running | finished | interrupted | failed
        executor TEXT NOT NULL,
        workers INTEGER NOT NULL,
        hostname TEXT NOT NULL,
        provenance TEXT NOT NULL,                 -- JSON: package versions, machine, git commit
        runs_recorded INTEGER NOT NULL DEFAULT 0
    );
-- view dynamic_metrics_long
CREATE VIEW dynamic_metrics_long AS
        SELECT c.name AS campaign, d.experiment, d.input, d.run_key, p.sequence AS execution_sequence, p.mode,
               p.target, m.planner, m.metric, m.value, m.run_id, d.campaign_id
        FROM metrics m JOIN dynamic_plans p ON p.run_id = m.run_id JOIN dynamic_runs d ON d.id = p.dynamic_run_id
        JOIN campaigns c ON c.id = d.campaign_id;
-- view metrics_long
CREATE VIEW metrics_long AS
        SELECT c.name AS campaign, e.name AS experiment, r.query AS query, m.execution_sequence,
               m.planner, m.metric, m.value, m.run_id, r.campaign_id
        FROM metrics m JOIN runs r ON r.id = m.run_id JOIN experiments e ON e.id = m.experiment_id
        JOIN campaigns c ON c.id = r.campaign_id;
