openapi: 3.0.3
info:
  title: deltamap
  version: "1"
  description: >
    Visual place recognition with delta descriptors and SeqMatch. Errors are
    {"error": {"code", "message", "request_id"}} with the status of docs/api.md.
    Descriptor bodies are .npy (application/x-npy or application/octet-stream,
    sniffed by magic), JSON {"descriptors": [[...]]}, or raw float32 with X-Shape: N,D.
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
  schemas:
    Error:
      type: object
      properties:
        error:
          type: object
          properties:
            code: {type: string}
            message: {type: string}
            request_id: {type: string}
            expected_seq: {type: integer}
    MapConfig:
      type: object
      required: [dim]
      properties:
        dim: {type: integer}
        descriptor: {type: string, enum: [delta, smooth, raw]}
        delta_length: {type: integer}
        pca_components: {type: integer}
        seqmatch_length: {type: integer}
        index: {type: string, enum: [auto, exact, flann]}
    Frame:
      type: object
      properties:
        seq: {type: integer}
        status: {type: string, enum: [warming_up, matched, no_match]}
        centre: {type: integer}
        match:
          type: object
          nullable: true
          properties:
            traverse: {type: string}
            frame: {type: integer}
            position: {type: array, items: {type: number}, nullable: true}
            score: {type: number}
            single_frame_score: {type: number}
            ratio: {type: number}
        current_frame_estimate: {type: integer, nullable: true}
  responses:
    Error:
      description: error
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
security:
  - bearer: []
paths:
  /v1/maps:
    get:
      summary: list maps
      responses: {"200": {description: maps}, default: {$ref: "#/components/responses/Error"}}
  /v1/maps/{map}:
    parameters: [{name: map, in: path, required: true, schema: {type: string}}]
    put:
      summary: create a map (200 if it exists with the same config, 409 if different)
      requestBody: {content: {application/json: {schema: {$ref: "#/components/schemas/MapConfig"}}}}
      responses: {"201": {description: created}, "200": {description: exists}, default: {$ref: "#/components/responses/Error"}}
    get:
      summary: map status
      responses: {"200": {description: status}, default: {$ref: "#/components/responses/Error"}}
    delete:
      summary: delete a map
      responses: {"200": {description: deleted}, default: {$ref: "#/components/responses/Error"}}
  /v1/maps/{map}/traverses:
    parameters: [{name: map, in: path, required: true, schema: {type: string}}]
    get:
      summary: committed traverses
      responses: {"200": {description: traverses}, default: {$ref: "#/components/responses/Error"}}
  /v1/maps/{map}/traverses/{traverse}:
    parameters:
      - {name: map, in: path, required: true, schema: {type: string}}
      - {name: traverse, in: path, required: true, schema: {type: string}}
    put:
      summary: upload a whole traverse; builds in the background
      requestBody: {content: {application/x-npy: {}, application/octet-stream: {}, application/json: {}}}
      responses: {"202": {description: building}, default: {$ref: "#/components/responses/Error"}}
    delete:
      summary: delete a traverse (or its staged chunks)
      responses: {"200": {description: deleted}, default: {$ref: "#/components/responses/Error"}}
  /v1/maps/{map}/traverses/{traverse}/chunks:
    parameters:
      - {name: map, in: path, required: true, schema: {type: string}}
      - {name: traverse, in: path, required: true, schema: {type: string}}
      - {name: offset, in: query, required: true, schema: {type: integer}}
    post:
      summary: stage a chunk of frames at an offset (retries are acknowledged)
      requestBody: {content: {application/x-npy: {}, application/octet-stream: {}, application/json: {}}}
      responses: {"200": {description: staged}, default: {$ref: "#/components/responses/Error"}}
  /v1/maps/{map}/traverses/{traverse}/commit:
    parameters:
      - {name: map, in: path, required: true, schema: {type: string}}
      - {name: traverse, in: path, required: true, schema: {type: string}}
    post:
      summary: build the staged traverse in the background
      responses: {"202": {description: building}, default: {$ref: "#/components/responses/Error"}}
  /v1/maps/{map}/traverses/{traverse}/positions:
    parameters:
      - {name: map, in: path, required: true, schema: {type: string}}
      - {name: traverse, in: path, required: true, schema: {type: string}}
    put:
      summary: N x 2 positions of a committed traverse
      requestBody: {content: {application/x-npy: {}, application/json: {}}}
      responses: {"200": {description: stored}, default: {$ref: "#/components/responses/Error"}}
  /v1/maps/{map}/sessions:
    parameters: [{name: map, in: path, required: true, schema: {type: string}}]
    post:
      summary: open a vehicle session (429 with Retry-After at the cap)
      requestBody:
        content:
          application/json:
            schema:
              type: object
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
      responses: {"201": {description: "{session_id, expires_in_s, map, generation, search}"}, default: {$ref: "#/components/responses/Error"}}
  /v1/maps/{map}/match:
    parameters:
      - {name: map, in: path, required: true, schema: {type: string}}
      - {name: seqmatch_length, in: query, schema: {type: integer}}
      - {name: candidates, in: query, schema: {type: integer}}
      - {name: causal, in: query, schema: {type: boolean}}
      - {name: ranked, in: query, schema: {type: boolean}, description: "add each frame's top-K candidate frames, best first"}
    post:
      summary: match a whole query traverse (JSON, or .npy with Accept application/x-npy)
      requestBody: {content: {application/x-npy: {}, application/json: {}}}
      responses: {"200": {description: "{frames: [Frame]}"}, default: {$ref: "#/components/responses/Error"}}
  /v1/maps/{map}/distances:
    parameters:
      - {name: map, in: path, required: true, schema: {type: string}}
      - {name: traverse, in: query, schema: {type: string}, description: "reference traverse (default: the first)"}
    post:
      summary: cosine distances of a query traverse's descriptors to one reference traverse, query frames x reference frames float32 .npy (NaN at boundary frames)
      requestBody: {content: {application/x-npy: {}, application/json: {}}}
      responses: {"200": {description: ".npy float32 matrix", content: {application/x-npy: {}}}, default: {$ref: "#/components/responses/Error"}}
  /v1/sessions/{id}/frames:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
      - {name: seq, in: query, schema: {type: integer}}
    post:
      summary: post a batch; a repeated batch gets the same answer, a gap gets 409 with expected_seq
      requestBody: {content: {application/x-npy: {}, application/json: {}}}
      responses:
        "200":
          description: matches
          content:
            application/json:
              schema:
                type: object
                properties:
                  frames: {type: array, items: {$ref: "#/components/schemas/Frame"}}
        default: {$ref: "#/components/responses/Error"}
  /v1/sessions/{id}:
    parameters: [{name: id, in: path, required: true, schema: {type: string}}]
    get:
      summary: session state
      responses: {"200": {description: state}, default: {$ref: "#/components/responses/Error"}}
    delete:
      summary: close a session
      responses: {"200": {description: closed}, default: {$ref: "#/components/responses/Error"}}
  /livez:
    get:
      summary: liveness (shallow)
      security: []
      responses: {"200": {description: ok}}
  /readyz:
    get:
      summary: readiness (503 while loading or shutting down)
      security: []
      responses: {"200": {description: ready}, "503": {description: not ready}}
  /metrics:
    get:
      summary: Prometheus text format
      security: []
      responses: {"200": {description: metrics}}
  /version:
    get:
      summary: build info
      security: []
      responses: {"200": {description: version}}
