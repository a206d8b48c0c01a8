openapi: 3.0.3
info:
  title: deltamap
  version: "1"
  description: >
    Visual place recognition with delta descriptors and SeqMatch. Errors are
    {"error": {"code", "message", "request_id"}} with the status of docs/api.md.
    Descriptor bodies are .npy (application/x-npy or application/octet-stream,
    sniffed by magic), JSON {"descriptors": [[...]]}, or raw little-endian values
    with X-Shape: N,D (and X-Dtype, a NumPy descr; default <f4).
    Every JSON answer below is checked against the server's real answers by
    tests/unit/api/spec_test.cc: the schemas list every field the server sends
    (additionalProperties: false), so a renamed or new field fails that test.
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
  parameters:
    Map: {name: map, in: path, required: true, schema: {type: string}}
    Traverse: {name: traverse, in: path, required: true, schema: {type: string}}
    Session: {name: id, in: path, required: true, schema: {type: string}}
  schemas:
    Error:
      type: object
      additionalProperties: false
      required: [error]
      properties:
        error:
          type: object
          additionalProperties: false
          required: [code, message, request_id]
          properties:
            code: {type: string, description: "the internal status code, e.g. NotFound, Unprocessable"}
            message: {type: string}
            request_id: {type: string}
            expected_seq: {type: integer, description: "on a session sequence gap (409)"}
            writer: {type: string, description: "on a map write sent to a replica group member that is not the writer (409): the writer's node id"}
            writer_address: {type: string, description: "and its HOST:PORT (also the X-Deltamap-Writer header)"}
    FlannParams:
      type: object
      additionalProperties: false
      properties:
        branching: {type: integer}
        iterations: {type: integer}
        trees: {type: integer}
        checks: {type: integer}
    MapConfig:
      type: object
      additionalProperties: false
      required: [dim]
      properties:
        dim: {type: integer}
        descriptor: {type: string, enum: [delta, smooth, raw]}
        delta_length: {type: integer}
        pca_components: {type: integer}
        seqmatch_length: {type: integer}
        index: {type: string, enum: [auto, exact, flann]}
        sequence: {type: string, enum: [seqmatch, filter, raw], description: "sessions' and batch matches' default sequence method (default filter; records from before maps had one: seqmatch)"}
        whiten: {type: boolean, description: "shrinkage-whiten the PCA components (a = 3); needs pca_components > 0 (default false)"}
        flann: {$ref: "#/components/schemas/FlannParams"}
    Traverse:
      type: object
      additionalProperties: false
      required: [name, frames, vectors, first_centre, has_positions]
      properties:
        name: {type: string}
        frames: {type: integer}
        vectors: {type: integer}
        first_centre: {type: integer}
        has_positions: {type: boolean}
        frames_crc32: {type: integer, description: "CRC-32 (zlib) of the uploaded frames as float32 little-endian, row after row; absent for traverses committed before it was kept"}
    MapStatus:
      type: object
      additionalProperties: false
      required: [name, state, progress, phase, message, generation, frames, traverses, staging, config, stored_dim,
                 explained_variance, index, builds_queued, storage_error]
      properties:
        name: {type: string}
        state: {type: string, enum: [empty, ingesting, building, ready, failed]}
        progress: {type: number}
        phase: {type: string, description: "queued, pca, project, index or commit while building"}
        message: {type: string}
        generation: {type: integer}
        frames: {type: integer}
        traverses: {type: array, items: {$ref: "#/components/schemas/Traverse"}}
        staging:
          type: array
          items:
            type: object
            additionalProperties: false
            required: [traverse, contiguous_frames]
            properties:
              traverse: {type: string}
              contiguous_frames: {type: integer}
        config: {$ref: "#/components/schemas/MapConfig"}
        stored_dim: {type: integer}
        explained_variance: {type: number}
        index: {type: string}
        builds_queued: {type: integer}
        replicas: {type: integer, description: "in a replica group: followers serving this generation (a commit is durable once >= 1); absent outside a group"}
        storage_error:
          type: string
          description: "empty while the map's database takes writes; else why not (\"disk full: ...\"); writes resume by themselves when space returns"
    MapList:
      type: object
      additionalProperties: false
      required: [maps]
      properties:
        maps: {type: array, items: {$ref: "#/components/schemas/MapStatus"}}
    TraverseList:
      type: object
      additionalProperties: false
      required: [traverses]
      properties:
        traverses: {type: array, items: {$ref: "#/components/schemas/Traverse"}}
    Deleted:
      type: object
      additionalProperties: false
      required: [deleted]
      properties:
        deleted: {type: string}
    ChunkAck:
      type: object
      additionalProperties: false
      required: [offset, rows, duplicate, contiguous]
      properties:
        offset: {type: integer}
        rows: {type: integer}
        duplicate: {type: boolean}
        contiguous: {type: integer}
    BuildAccepted:
      type: object
      additionalProperties: false
      required: [map, traverse, state, queued]
      properties:
        map: {type: string}
        traverse: {type: string}
        state: {type: string, enum: [building, deleting]}
        queued: {type: integer, description: "builds ahead of this one"}
        frames: {type: integer, description: "frames received (whole-traverse upload)"}
    SessionList:
      type: object
      additionalProperties: false
      required: [sessions]
      properties:
        sessions: {type: array, items: {$ref: "#/components/schemas/SessionState"}}
    TracePoint:
      type: object
      additionalProperties: false
      required: [seq, centre, traverse, frame, status, confidence, accepted, revised]
      properties:
        seq: {type: integer, description: "the frame whose batch produced this answer"}
        centre: {type: integer, description: "the query frame the answer is for (-1 while warming up)"}
        traverse: {type: integer, description: "index into the map's traverses; -1 without a match"}
        frame: {type: integer, description: "the matched reference frame; -1 without a match"}
        status: {type: string, enum: [warming_up, matched, no_match, stationary]}
        confidence: {type: number}
        accepted: {type: boolean}
        revised: {type: boolean}
    Trace:
      type: object
      additionalProperties: false
      required: [session_id, map, next_seq, trace]
      properties:
        session_id: {type: string}
        map: {type: string}
        next_seq: {type: integer}
        trace: {type: array, items: {$ref: "#/components/schemas/TracePoint"}}
    Positions:
      type: object
      additionalProperties: false
      required: [map, traverse, positions]
      properties:
        map: {type: string}
        traverse: {type: string}
        positions: {type: array, items: {type: array, items: {type: number}, minItems: 2, maxItems: 2}}
    MapTraverse:
      type: object
      additionalProperties: false
      required: [map, traverse]
      properties:
        map: {type: string}
        traverse: {type: string}
    SessionOptions:
      type: object
      additionalProperties: false
      properties:
        seqmatch_length: {type: integer}
        candidates: {type: integer}
        max_ratio: {type: number}
        search: {type: string, enum: [auto, global, tracking]}
        track_window: {type: integer}
        global_every: {type: integer}
        global_checks: {type: integer}
        search_checks: {type: integer}
        track_max_ratio: {type: number}
        sequence: {type: string, enum: [seqmatch, filter, raw], nullable: true, description: "null = the map's"}
        min_confidence: {type: number, description: "accepted when confidence >= this; -1 = the method's default (filter 0.9, seqmatch and raw 0.5)"}
        lag: {type: integer, description: "the filter's fixed lag in frames, 0-20; -1 = 3"}
        velocities: {type: array, items: {type: number}, description: "SeqMatch slopes, at most 16, each in (0, 4]; empty = the straight diagonal"}
    SessionOpened:
      type: object
      additionalProperties: false
      required: [session_id, expires_in_s, map, generation, search, memory_bytes]
      properties:
        session_id: {type: string}
        expires_in_s: {type: number}
        map: {type: string}
        generation: {type: integer}
        search: {type: string, enum: [global, tracking]}
        memory_bytes: {type: integer, description: "the session's estimated memory, charged to the node's (--session-memory) and its key's (--session-memory-per-key) budgets"}
    SessionState:
      type: object
      additionalProperties: false
      required: [session_id, map, generation, next_seq, expires_in_s, search, tracking, global_searches, local_searches, memory_bytes]
      properties:
        session_id: {type: string}
        map: {type: string}
        generation: {type: integer}
        next_seq: {type: integer}
        expires_in_s: {type: number}
        search: {type: string, enum: [global, tracking]}
        tracking: {type: boolean}
        global_searches: {type: integer}
        local_searches: {type: integer}
        memory_bytes: {type: integer}
    Closed:
      type: object
      additionalProperties: false
      required: [closed]
      properties:
        closed: {type: string}
    Match:
      type: object
      additionalProperties: false
      required: [traverse, frame, position, score, single_frame_score, ratio]
      properties:
        traverse: {type: string}
        frame: {type: integer}
        position: {type: array, items: {type: number}, nullable: true}
        score: {type: number}
        single_frame_score: {type: number}
        ratio: {type: number}
    Frame:
      type: object
      additionalProperties: false
      required: [seq, status, centre, match, current_frame_estimate]
      properties:
        seq: {type: integer}
        status: {type: string, enum: [warming_up, matched, no_match, stationary]}
        centre: {type: integer}
        match:
          nullable: true
          allOf: [{$ref: "#/components/schemas/Match"}]
        current_frame_estimate: {type: integer, nullable: true}
        method: {type: string, enum: [seqmatch, filter, raw], description: "sessions: the sequence method that answered"}
        confidence: {type: number, description: "0-1; filter: posterior mass near the match; seqmatch and raw: 1 - ratio"}
        accepted: {type: boolean, description: "confidence >= the session's min_confidence (never when stationary)"}
        velocity: {type: number, description: "reference frames per query frame"}
        revised: {type: boolean, description: "a fixed-lag revision of an earlier centre; the latest answer for a centre stands"}
        ranked: {type: array, items: {type: integer}, description: "with ?ranked=1 on a batch match"}
        reason: {type: string, description: "why the frame has no match when something failed (e.g. the map's search); absent otherwise"}
    Frames:
      type: object
      additionalProperties: false
      required: [frames]
      properties:
        frames: {type: array, items: {$ref: "#/components/schemas/Frame"}}
    Liveness:
      type: object
      additionalProperties: false
      required: [status]
      properties:
        status: {type: string, enum: [ok]}
    Readiness:
      type: object
      additionalProperties: false
      required: [status, maps]
      properties:
        status: {type: string, enum: [ready, degraded, loading, shutting_down, waiting_for_backup, draining]}
        maps: {type: object, additionalProperties: {type: string}}
        reason: {type: string, description: "why the node is degraded (200): its backups have failed for longer than --backup-degraded-after"}
    BackupManifest:
      type: object
      additionalProperties: false
      required: [format, id, created, node, catalog_backup, maps, size, bytes_added, seconds]
      properties:
        format: {type: integer, enum: [1]}
        id: {type: integer, description: "the backup's number in its directory, 1, 2, ..."}
        created: {type: integer, description: seconds since the epoch}
        node: {type: string, description: "the writer's --node-id"}
        term: {type: integer, description: "the writer's election term in a replica group (0 outside one); followers refuse an older term"}
        deleted: {type: array, items: {type: integer}, description: "ids of the maps deleted on purpose (a later backup may lack only these)"}
        pending:
          type: array
          description: "commits acknowledged and building when the backup was taken; their staged frames are kept in `file` so the next writer builds them"
          items:
            type: object
            additionalProperties: false
            required: [map, id, traverse, frames, file]
            properties:
              map: {type: string}
              id: {type: integer}
              traverse: {type: string}
              frames: {type: integer}
              file: {type: string, description: "raw float32 rows, relative to the backup directory (pending/<id>/<traverse>.f32)"}
        catalog_backup: {type: integer, description: "BackupEngine backup id of the catalog's database"}
        maps:
          type: array
          items:
            type: object
            additionalProperties: false
            required: [name, id, generation, frames, backup, size]
            properties:
              name: {type: string}
              id: {type: integer}
              generation: {type: integer, description: the generation the backup holds}
              frames: {type: integer}
              backup: {type: integer, description: "BackupEngine backup id in maps/<id>"}
              size: {type: integer, description: bytes of that backup's files}
        size: {type: integer, description: "bytes of every file the backup needs, shared with earlier ones or not"}
        bytes_added: {type: integer, description: bytes this backup added to the directory}
        seconds: {type: number}
    GroupStatus:
      type: object
      additionalProperties: false
      required: [group, node, role, term, writer, writer_address, serving_backup, maps]
      properties:
        group: {type: string}
        node: {type: string}
        role: {type: string, enum: [writer, follower, candidate]}
        term: {type: integer, description: "the writer's term (the create revision of its etcd election key)"}
        writer: {type: string, description: "the writer's node id; empty while none is elected"}
        writer_address: {type: string}
        serving_backup: {type: integer}
        maps: {type: object, additionalProperties: {type: integer}, description: "map -> generation this node serves"}
    Drain:
      type: object
      additionalProperties: false
      required: [draining]
      properties:
        draining: {type: boolean}
    BackupList:
      type: object
      additionalProperties: false
      required: [backup_dir, backups]
      properties:
        backup_dir: {type: string}
        backups: {type: array, items: {$ref: "#/components/schemas/BackupManifest"}, description: oldest first}
        damaged: {type: array, items: {type: string}, description: "manifests that cannot be read, skipped: the file and what is wrong"}
        follower:
          type: object
          description: only on a follower (--follow) or a replica group member
          additionalProperties: false
          required: [backup_dir, serving, serving_term, newest, refused, refusal, last_poll, error, last_restore_seconds]
          properties:
            backup_dir: {type: string}
            serving: {type: integer, description: "backup id served; 0 = none yet"}
            serving_term: {type: integer}
            newest: {type: integer}
            refused: {type: integer, description: "manifests refused since start (an older id or term, maps lost without a recorded delete)"}
            refusal: {type: string, description: "why the last one was refused"}
            last_poll: {type: integer}
            error: {type: string, description: "why the last look failed; empty when it worked"}
            last_restore_seconds: {type: number}
    Version:
      type: object
      additionalProperties: false
      required: [version, api]
      properties:
        version: {type: string}
        api: {type: string}
  responses:
    Error:
      description: error
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
  requestBodies:
    Descriptors:
      content: {application/x-npy: {}, application/octet-stream: {}, application/json: {}}
security:
  - bearer: []
paths:
  /v1/maps:
    get:
      operationId: listMaps
      summary: list maps
      responses:
        "200":
          description: every map's status
          content: {application/json: {schema: {$ref: "#/components/schemas/MapList"}}}
        default: {$ref: "#/components/responses/Error"}
  /v1/maps/{map}:
    parameters: [{$ref: "#/components/parameters/Map"}]
    put:
      operationId: createMap
      summary: create a map (200 if it exists with the same config, 409 if different)
      requestBody: {content: {application/json: {schema: {$ref: "#/components/schemas/MapConfig"}}}}
      responses:
        "201":
          description: created
          content: {application/json: {schema: {$ref: "#/components/schemas/MapStatus"}}}
        "200":
          description: exists with the same configuration
          content: {application/json: {schema: {$ref: "#/components/schemas/MapStatus"}}}
        default: {$ref: "#/components/responses/Error"}
    get:
      operationId: getMap
      summary: map status (state "building", phase "queued" while a build waits)
      responses:
        "200":
          description: status
          content: {application/json: {schema: {$ref: "#/components/schemas/MapStatus"}}}
        default: {$ref: "#/components/responses/Error"}
    delete:
      operationId: deleteMap
      summary: delete a map
      responses:
        "200":
          description: deleted
          content: {application/json: {schema: {$ref: "#/components/schemas/Deleted"}}}
        default: {$ref: "#/components/responses/Error"}
  /v1/maps/{map}/traverses:
    parameters: [{$ref: "#/components/parameters/Map"}]
    get:
      operationId: listTraverses
      summary: committed traverses
      responses:
        "200":
          description: traverses
          content: {application/json: {schema: {$ref: "#/components/schemas/TraverseList"}}}
        default: {$ref: "#/components/responses/Error"}
  /v1/maps/{map}/traverses/{traverse}:
    parameters: [{$ref: "#/components/parameters/Map"}, {$ref: "#/components/parameters/Traverse"}]
    put:
      operationId: uploadTraverse
      summary: upload a whole traverse; refused at once if it cannot be committed, else built on the build pool
      requestBody: {$ref: "#/components/requestBodies/Descriptors"}
      responses:
        "202":
          description: queued for building
          content: {application/json: {schema: {$ref: "#/components/schemas/BuildAccepted"}}}
        default: {$ref: "#/components/responses/Error"}
    delete:
      operationId: deleteTraverse
      summary: delete a committed traverse (index rebuilt on the build pool, 202) or a staged one (200)
      responses:
        "202":
          description: the rebuild without it is queued
          content: {application/json: {schema: {$ref: "#/components/schemas/BuildAccepted"}}}
        "200":
          description: staged chunks dropped
          content: {application/json: {schema: {$ref: "#/components/schemas/Deleted"}}}
        default: {$ref: "#/components/responses/Error"}
  /v1/maps/{map}/traverses/{traverse}/chunks:
    parameters:
      - {$ref: "#/components/parameters/Map"}
      - {$ref: "#/components/parameters/Traverse"}
      - {name: offset, in: query, required: true, schema: {type: integer}}
    post:
      operationId: stageChunk
      summary: stage a chunk of frames at an offset (retries are acknowledged)
      requestBody: {$ref: "#/components/requestBodies/Descriptors"}
      responses:
        "200":
          description: staged
          content: {application/json: {schema: {$ref: "#/components/schemas/ChunkAck"}}}
        default: {$ref: "#/components/responses/Error"}
  /v1/maps/{map}/traverses/{traverse}/commit:
    parameters: [{$ref: "#/components/parameters/Map"}, {$ref: "#/components/parameters/Traverse"}]
    post:
      operationId: commitTraverse
      summary: build the staged traverse on the build pool (404 nothing staged, 409 a gap or committed, 422 fewer than L frames)
      responses:
        "202":
          description: queued for building
          content: {application/json: {schema: {$ref: "#/components/schemas/BuildAccepted"}}}
        default: {$ref: "#/components/responses/Error"}
  /v1/maps/{map}/traverses/{traverse}/positions:
    parameters: [{$ref: "#/components/parameters/Map"}, {$ref: "#/components/parameters/Traverse"}]
    get:
      operationId: getPositions
      summary: the traverse's positions (404 when it has none)
      responses:
        "200":
          description: frames x 2 positions
          content: {application/json: {schema: {$ref: "#/components/schemas/Positions"}}}
        default: {$ref: "#/components/responses/Error"}
    put:
      operationId: putPositions
      summary: N x 2 positions of a committed traverse
      requestBody: {content: {application/x-npy: {}, application/json: {}}}
      responses:
        "200":
          description: stored
          content: {application/json: {schema: {$ref: "#/components/schemas/MapTraverse"}}}
        default: {$ref: "#/components/responses/Error"}
  /v1/maps/{map}/sessions:
    parameters: [{$ref: "#/components/parameters/Map"}]
    post:
      operationId: openSession
      summary: open a vehicle session (429 with Retry-After at the cap)
      requestBody: {content: {application/json: {schema: {$ref: "#/components/schemas/SessionOptions"}}}}
      responses:
        "201":
          description: opened
          content: {application/json: {schema: {$ref: "#/components/schemas/SessionOpened"}}}
        default: {$ref: "#/components/responses/Error"}
  /v1/maps/{map}/match:
    parameters:
      - {$ref: "#/components/parameters/Map"}
      - {name: seqmatch_length, in: query, schema: {type: integer}}
      - {name: candidates, in: query, schema: {type: integer}}
      - {name: causal, in: query, schema: {type: boolean}}
      - {name: ranked, in: query, schema: {type: boolean}, description: "add each frame's top-K candidate frames, best first"}
      - {name: sequence, in: query, schema: {type: string, enum: [seqmatch, filter, raw]}, description: "filter, raw: a session's pipeline with that method, its final answer per frame. Default: the map's method, or seqmatch when seqmatch_length, causal, velocities or ranked is given (400 with filter or raw)"}
      - {name: lag, in: query, schema: {type: integer}, description: "the filter's fixed lag, 0-20 (default 3)"}
      - {name: velocities, in: query, schema: {type: string}, description: "SeqMatch slopes, comma-separated (e.g. 0.8,0.9,1,1.1,1.25)"}
    post:
      operationId: matchTraverse
      summary: match a whole query traverse (JSON, or N x 6 float64 .npy with Accept application/x-npy)
      requestBody: {$ref: "#/components/requestBodies/Descriptors"}
      responses:
        "200":
          description: one frame object per query frame
          content:
            application/json: {schema: {$ref: "#/components/schemas/Frames"}}
            application/x-npy: {}
        default: {$ref: "#/components/responses/Error"}
  /v1/maps/{map}/distances:
    parameters:
      - {$ref: "#/components/parameters/Map"}
      - {name: traverse, in: query, schema: {type: string}, description: "reference traverse (default: the first)"}
    post:
      operationId: distanceMatrix
      summary: cosine distances of a query traverse's descriptors to one reference traverse, query frames x reference frames float32 .npy (NaN at boundary frames)
      requestBody: {$ref: "#/components/requestBodies/Descriptors"}
      responses:
        "200": {description: ".npy float32 matrix", content: {application/x-npy: {}}}
        default: {$ref: "#/components/responses/Error"}
  /v1/sessions/{id}/frames:
    parameters:
      - {$ref: "#/components/parameters/Session"}
      - {name: seq, in: query, schema: {type: integer}}
    post:
      operationId: postFrames
      summary: post a batch; a repeated batch gets the same answer, a gap gets 409 with expected_seq
      requestBody: {$ref: "#/components/requestBodies/Descriptors"}
      responses:
        "200":
          description: one frame object per posted frame
          content: {application/json: {schema: {$ref: "#/components/schemas/Frames"}}}
        default: {$ref: "#/components/responses/Error"}
  /v1/sessions:
    get:
      operationId: listSessions
      summary: every open session (admin key)
      responses:
        "200":
          description: sessions
          content: {application/json: {schema: {$ref: "#/components/schemas/SessionList"}}}
        default: {$ref: "#/components/responses/Error"}
  /v1/sessions/{id}/trace:
    parameters:
      - {$ref: "#/components/parameters/Session"}
      - {name: since, in: query, schema: {type: integer}, description: "only answers from this seq on (default 0)"}
    get:
      operationId: getSessionTrace
      summary: the session's last 512 answers, oldest first (revisions included), for drawing a match trace
      responses:
        "200":
          description: trace
          content: {application/json: {schema: {$ref: "#/components/schemas/Trace"}}}
        default: {$ref: "#/components/responses/Error"}
  /v1/sessions/{id}:
    parameters: [{$ref: "#/components/parameters/Session"}]
    get:
      operationId: getSession
      summary: session state
      responses:
        "200":
          description: state
          content: {application/json: {schema: {$ref: "#/components/schemas/SessionState"}}}
        default: {$ref: "#/components/responses/Error"}
    delete:
      operationId: closeSession
      summary: close a session
      responses:
        "200":
          description: closed
          content: {application/json: {schema: {$ref: "#/components/schemas/Closed"}}}
        default: {$ref: "#/components/responses/Error"}
  /livez:
    get:
      operationId: livez
      summary: liveness (shallow)
      security: []
      responses:
        "200":
          description: ok
          content: {application/json: {schema: {$ref: "#/components/schemas/Liveness"}}}
  /v1/admin/backups:
    post:
      operationId: createBackup
      summary: back up the live store into --backup-dir (admin key; incremental; 409 on a follower or without --backup-dir)
      responses:
        "201":
          description: the new backup
          content: {application/json: {schema: {$ref: "#/components/schemas/BackupManifest"}}}
        default: {$ref: "#/components/responses/Error"}
    get:
      operationId: listBackups
      summary: the backups in the backup directory (a follower's, the one it follows), and on a follower what it serves
      responses:
        "200":
          description: backups
          content: {application/json: {schema: {$ref: "#/components/schemas/BackupList"}}}
        default: {$ref: "#/components/responses/Error"}
  /v1/admin/group:
    get:
      operationId: getGroup
      summary: "(admin key) this replica group member's view: its role, the writer and its term, what it serves (404 outside a group)"
      responses:
        "200":
          description: the member's view
          content: {application/json: {schema: {$ref: "#/components/schemas/GroupStatus"}}}
        default: {$ref: "#/components/responses/Error"}
  /v1/admin/backup-files:
    get:
      operationId: listBackupFiles
      summary: "(admin key) the backup directory's files, for followers that copy them (--backup-transfer http)"
      responses:
        "200":
          description: the files
          content:
            application/json:
              schema:
                type: object
                additionalProperties: false
                required: [files]
                properties:
                  files:
                    type: array
                    items:
                      type: object
                      additionalProperties: false
                      required: [path, size]
                      properties:
                        path: {type: string, description: "relative to the backup directory"}
                        size: {type: integer}
                        hash: {type: string, description: "Hash64 of the content (decimal) for files of at most 1 MiB"}
        default: {$ref: "#/components/responses/Error"}
  /v1/admin/backup-file:
    get:
      operationId: readBackupFile
      summary: "(admin key) bytes [offset, offset + length) of one backup file, length at most 8 MiB"
      parameters:
        - {name: path, in: query, required: true, schema: {type: string}}
        - {name: offset, in: query, schema: {type: integer, minimum: 0}}
        - {name: length, in: query, schema: {type: integer, minimum: 1, maximum: 8388608}}
      responses:
        "200": {description: the bytes, content: {application/octet-stream: {}}}
        default: {$ref: "#/components/responses/Error"}
  /v1/admin/drain:
    put:
      operationId: drain
      summary: "(admin key) /readyz answers 503 draining: proxies send no new sessions; open sessions and every other route go on (201; 200 when already draining)"
      responses:
        "200": {description: already draining, content: {application/json: {schema: {$ref: "#/components/schemas/Drain"}}}}
        "201": {description: draining, content: {application/json: {schema: {$ref: "#/components/schemas/Drain"}}}}
        default: {$ref: "#/components/responses/Error"}
    delete:
      operationId: undrain
      summary: (admin key) ready again
      responses:
        "200": {description: not draining, content: {application/json: {schema: {$ref: "#/components/schemas/Drain"}}}}
        default: {$ref: "#/components/responses/Error"}
  /readyz:
    get:
      operationId: readyz
      summary: readiness (503 while loading, shutting down, or a follower waiting for its first backup)
      security: []
      responses:
        "200":
          description: ready
          content: {application/json: {schema: {$ref: "#/components/schemas/Readiness"}}}
        "503":
          description: not ready
          content: {application/json: {schema: {$ref: "#/components/schemas/Readiness"}}}
  /metrics:
    get:
      operationId: metrics
      summary: Prometheus text format (served by deltamapd itself, before the API)
      security: []
      responses:
        "200": {description: metrics, content: {text/plain: {}}}
        default: {$ref: "#/components/responses/Error"}
  /version:
    get:
      operationId: version
      summary: build info
      security: []
      responses:
        "200":
          description: version
          content: {application/json: {schema: {$ref: "#/components/schemas/Version"}}}
